# excite3 — 50 s of driving that `formctl identify` can read the plant from: three e-puck2s
# in column along a zigzag whose rounded corners are steps in the heading rate (±1.6 rad/s for
# a second, then 2.5 s straight), the followers' spacing corrections steps in v. Everything stays
# within the e-puck's reach: 0.08 m/s ± 1.6 rad/s · 26.5 mm = 0.122 m/s per wheel of 0.129.
# Drive it, identify the plant from the folder, sweep mu on that plant (docs/how-to/identify.md).
# Units: metres, seconds, radians, hertz. `formctl schema` prints every field with its default.
name: excite3
description: A minute of steps in heading rate and speed to identify the robots' plant from.
seed: 1                      # seed of the pose noise (simulation and emulated tracker only)

time:
  duration: 50.0             # length of the run [s]: 4 m of the 4.4 m zigzag at 0.08 m/s
  dt: 0.02                   # control period [s] (50 Hz; a serial e-puck sustains 10-50 Hz)
  settle: 10.0               # start-up transient left out of the verdict [s]
  substeps: 4                # integration substeps of model (1) per period (simulation only)

trajectory:
  kind: polyline             # a zigzag, out and back inside 1.2 m x 0.8 m
  points:
    - [0.0, 0.0]
    - [0.2, 0.25]
    - [0.4, 0.0]
    - [0.6, 0.25]
    - [0.8, 0.0]
    - [1.0, 0.25]
    - [1.0, 0.55]
    - [0.8, 0.8]
    - [0.6, 0.55]
    - [0.4, 0.8]
    - [0.2, 0.55]
    - [0.0, 0.8]
    - [-0.2, 0.55]
    - [0.0, 0.3]
    - [0.2, 0.05]
  corner_radius: 0.05        # corners: arcs of 5 cm, 1.6 rad/s at 0.08 m/s
  speed: 0.08                # target speed along the path [m/s], 62 % of the e-puck's 0.129

formation:
  kind: column               # column | line | wedge | custom
  robots: 3                  # leader + 2 followers (`drive --robots 1` drives the leader alone)
  spacing: 0.2               # distance between neighbours along the path [m]

disturbance:                 # none: identify reads the plant, and m(t) would hide its bias
  scale: 0.0

controller:
  A: [0.5, 0.5, 1.5]         # diagonal of A in F = A(x_r - x) [1/s] (eq. 13)
  mu: 0.5                    # [s]: stable with epuck3-real's plant (docs/explanation/stability.md)
  law: adaptive              # adaptive (Theta, eq. 12) | integral | none
  feedforward: true          # add the reference velocity to F and steer toward the lane
  differentiator:
    kind: lowpass            # difference | lowpass | tracking
    tau: 0.1                 # filter time constant [s]
  theta_limit: [0.1, 2.0]    # |Theta| bound per channel [m/s, rad/s]: within the e-puck's reach

sensing:                     # pose noise of `formctl run` and of the emulated tracker
  noise_xy: 0.001            # position noise std [m] (an overhead camera with markers)
  noise_psi: 0.01            # heading noise std [rad]

criteria:                    # a loose verdict: this run is for identification, not for the claims
  formation_error_pct: 25.0  # max formation error [% of spacing]
  path_deviation_m: 0.05     # max deviation from the path [m]

drive:                       # the real-robot loop (`formctl drive`); command-line options override
  accel_v: 5.0               # |dv/dt| limit [m/s^2] and
  accel_omega: 100.0         # |domega/dt| limit [rad/s^2]: a step reaches the wheels in one tick,
                             # as identify assumes (it reads the controller's command; epuck3's
                             # 0.5 and 10 turn a 1.6 rad/s step into a 0.16 s ramp, lag to it)
