# epuck3 — three real e-puck2 robots in a column, 0.2 m apart, along a short sinusoid that fits
# a table-top arena (about 2.4 m x 0.6 m), driven at 20 Hz by `formctl drive scenarios/epuck3.yaml`.
# Rehearse it without hardware: `formctl emulate scenarios/epuck3.yaml --tracker udp://127.0.0.1:5005`
# in one terminal, then in another
# `formctl drive scenarios/epuck3.yaml --poses udp://127.0.0.1:5005 -p socket://127.0.0.1:7777
#  -p socket://127.0.0.1:7778 -p socket://127.0.0.1:7779`.
# With the synthetic overhead camera instead (docs/how-to/real-robots.md, "Ground truth"):
# `formctl emulate scenarios/epuck3.yaml --camera tcp://127.0.0.1:5600 --camera-calibration
#  calibration.json --tracker udp://127.0.0.1:5006 --set sensing.noise_xy=0 --set sensing.noise_psi=0`,
# `formctl track -S scenarios/epuck3.yaml --stream tcp://127.0.0.1:5600 --send udp://127.0.0.1:5005`,
# and drive as above with `--truth udp://127.0.0.1:5006` (the emulator's true poses).
# Units: metres, seconds, radians, hertz; wheel speeds in steps/s. `formctl schema` lists every
# field with its default. The pose source and the link settings are in `drive:` at the end; the
# command line (--poses, --cmd-timeout, ...) overrides them.
name: epuck3                 # results go to results/epuck3/<timestamp>/
# description: shown in summaries and the report
description: Three e-puck2 robots in column along a table-top sinusoid, 20 Hz over serial links.
seed: 1                      # seed of the pose noise (simulation and emulated tracker only)

time:
  duration: 30.0             # length of the run [s]: 1.2 m of path at 0.04 m/s
  dt: 0.05                   # control period [s] (20 Hz; a serial e-puck sustains 10-50 Hz)
  settle: 10.0               # start-up transient left out of the verdict [s]
  substeps: 4                # integration substeps of model (1) per period (simulation only)

trajectory:
  kind: sinusoid             # sinusoid | polyline | spline
  amplitude: 0.15            # lateral amplitude [m]
  wavelength: 1.6            # wavelength along x [m]
  length: 2.0                # extent along x [m]
  speed: 0.04                # target speed along the path [m/s], a third of the e-puck's 0.129

formation:
  kind: column               # column | line | wedge | custom
  robots: 3                  # leader + 2 followers, one serial port each
  spacing: 0.2               # distance between neighbours along the path [m] (the paper's)

robots:                      # per robot, in formation order (robot 0 leads)
  - port: /dev/rfcomm0       # Bluetooth RFCOMM channel 2 (`rfcomm bind /dev/rfcomm0 <MAC> 2`);
                             # over USB use /dev/serial/by-id/... of the 0483:5740 port
    tracker_id: 1            # marker id of this robot in the tracker's stream (--poses udp://)
    wheel_radius: 0.0205     # wheel radius [m] (drivers use 0.020; measure yours)
    axle: 0.053              # distance between the wheels [m] (one driver uses 0.05685)
    steps_per_rev: 1000      # motor steps per wheel revolution
    wheel_limit: 1000.0      # |wheel speed| limit [steps/s]; the firmware clamps at 1100
    # initial: [x, y, psi]   # start pose [m, m, rad] for odometry; default: on its reference
  - port: /dev/rfcomm1       # second robot (first follower)
    tracker_id: 2            # its marker id
    wheel_radius: 0.0205     # [m]
    axle: 0.053              # [m]
    steps_per_rev: 1000      # [steps/rev]
    wheel_limit: 1000.0      # [steps/s]
  - port: /dev/rfcomm2       # third robot (second follower)
    tracker_id: 3            # its marker id
    wheel_radius: 0.0205     # [m]
    axle: 0.053              # [m]
    steps_per_rev: 1000      # [steps/rev]
    wheel_limit: 1000.0      # [steps/s]

disturbance:                 # m_i(t) of model (1); real robots bring their own, so this only
  scale: 1.0                 # acts in `formctl run` and `formctl emulate` (multiplier of all terms)
  robots:                    # one entry for all robots: bias + harmonics per channel
    - v:                     # on the linear velocity [m/s]
        harmonics: [{amplitude: 0.015, frequency: 0.10, phase: 0.0}]
      omega:                 # on the angular velocity [rad/s]
        harmonics: [{amplitude: 0.30, frequency: 0.07, phase: 1.0}]

controller:
  A: [0.5, 0.5, 1.5]         # diagonal of A in F = A(x_r - x) [1/s] (eq. 13)
  mu: 0.15                   # fast contour (12) [s]: at 20 Hz it is unstable below 0.05 s with a
                             # tick of link delay, so three times that (the paper's 0.05 is for 100 Hz)
  adaptive: true             # include Theta; `formctl drive --set controller.adaptive=false` = baseline
  feedforward: true          # add the reference velocity to F and steer toward the lane
  differentiator:
    kind: lowpass            # difference | lowpass | tracking
    tau: 0.1                 # filter time constant [s]: two ticks, smooths tracker noise
  theta_limit: [0.1, 2.0]    # |Theta| bound per channel [m/s, rad/s]: within the e-puck's reach

sensing:                     # pose noise of `formctl run` and of the emulated tracker
  noise_xy: 0.001            # position noise std [m] (an overhead camera with markers)
  noise_psi: 0.01            # heading noise std [rad]

criteria:                    # the paper's claims, checked for t >= time.settle
  formation_error_pct: 5.0   # max formation error [% of spacing]
  path_deviation_m: 0.01     # max deviation from the path [m]

drive:                       # the real-robot loop (`formctl drive`); command-line options override
  model: epuck2              # epuck2 (binary advanced sercom v2) | epuck1 (ASCII commands)
  poses: odom                # odom (each robot dead-reckons from its start pose) |
                             # udp://HOST:PORT (an overhead tracker) | file:PATH | - (stdin)
  stale_after: 0.3           # a pose older than this is lost: robots stopped [s]
  lost_abort: 1.0            # poses lost for this long end the run [s]
  cmd_timeout: 0.5           # no fresh control output for this long: brake to zero [s]
  link_timeout: 0.1          # wait for one reply [s]
  retries: 2                 # extra attempts after a missing or corrupt reply
  accel_v: 0.5               # |dv/dt| limit [m/s^2]
  accel_omega: 10.0          # |domega/dt| limit [rad/s^2]

tracking:                    # the overhead camera (`formctl track`, docs/how-to/tracking.md)
  calibration: calibration.json  # from `formctl track calibrate` (or `formctl emulate --camera-calibration`)
  dictionary: DICT_4X4_50    # marker dictionary of the robots' and anchors' markers
  marker_size: 0.05          # side of a robot marker's black square [m]
  marker_height: 0.05        # height of the markers on the robots [m] (an e-puck2's top)
  rate: 30                   # frames per second processed at most [Hz]
  anchors:                   # floor markers around the path and start poses, measured [m]
    - {id: 46, position: [-0.5, -0.4]}
    - {id: 47, position: [1.35, -0.4]}
    - {id: 48, position: [1.35, 0.4]}
    - {id: 49, position: [-0.5, 0.4]}
