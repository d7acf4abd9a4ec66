# epuck3-real — epuck3 (three e-puck2 robots in a column along a table-top sinusoid at 20 Hz) on
# the robot as measured, not on model (1): a link delay, a camera delay and frame rate, whole
# wheel steps, a small motor lag (the `plant:` section; docs/explanation/stability.md), and a mu chosen with
# formctl's own sweep and edge search to pass on noise seeds 1-20 at up to twice the camera delay
# (see controller.mu). `formctl run scenarios/epuck3-real.yaml` simulates it; `formctl emulate`
# of this file applies the same plant to the emulated robots.
# Rehearse it without hardware: `formctl emulate scenarios/epuck3.yaml --tracker udp://127.0.0.1:5005`
# in one terminal, then in another
# `formctl drive scenarios/epuck3.yaml --poses udp://127.0.0.1:5005 -p socket://127.0.0.1:7777
#  -p socket://127.0.0.1:7778 -p socket://127.0.0.1:7779`.
# Units: metres, seconds, radians, hertz; wheel speeds in steps/s. `formctl schema` lists every
# field with its default. The pose source and the link settings are in `drive:` at the end; the
# command line (--poses, --cmd-timeout, ...) overrides them.
name: epuck3-real            # results go to results/epuck3-real/<timestamp>/
# description: shown in summaries and the report
description: epuck3 with the measured plant - link and camera latency, whole wheel steps, motor lag.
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
  mu: 0.5                    # [s] stable from 0.205 (0.1 s camera), 0.305 (0.15 s), 0.433 (0.2 s):
                             #   `formctl sweep --scenario scenarios/epuck3-real.yaml 'mu=edge'
                             #   plant.pose_delay=0.1,0.15,0.2 --seeds 5`; the grid
                             #   `'mu=logspace(-1,0,11)' plant.pose_delay=0.1,0.15 --seeds 20` meets
                             #   the criteria on all 20 seeds from 0.25 (0.32 at 0.15 s) up, best at
                             #   0.25-0.4; 0.5 keeps 20 of 20 at 1x, 1.5x and 2x the camera delay
                             #   (`formctl run … --seeds 20 --set plant.pose_delay=0.15`)
  adaptive: true             # include Theta; `formctl drive --set controller.adaptive=false` = baseline
  feedforward: true          # add the reference velocity to F and steer toward the lane
  differentiator:
    kind: lowpass            # difference | lowpass | tracking
    tau: 0.1                 # filter time constant [s]: two ticks, smooths tracker noise
  theta_limit: [0.1, 2.0]    # |Theta| bound per channel [m/s, rad/s]: within the e-puck's reach

sensing:                     # pose noise of `formctl run` and of the emulated tracker
  noise_xy: 0.001            # position noise std [m] (an overhead camera with markers)
  noise_psi: 0.01            # heading noise std [rad]
  rate: 30.0                 # camera frames/s (epuck.md, Camera: a USB webcam at 30 frames/s);
                             # at 20 Hz control every tick sees a new frame

plant:                       # the robot beyond model (1) (docs/explanation/stability.md); each figure's source:
  command_delay: 0.05        # [s] link: "the command reaches the wheels about one 20 Hz tick after
                             # the pose it was built from" (shared/docs/epuck.md, Link); a drive
                             # against the emulator measures ~LINK_MS ms round trips in link.csv
                             # (latency_ms), a real RFCOMM link tens of ms: one tick either way
  pose_delay: 0.1            # [s] camera: a 30 frames/s webcam delivers a frame 1-3 frame times
                             # (33-100 ms) after capture, before detection (epuck.md, Camera): the
                             # late end, as detection adds to it; 2 ticks at 20 Hz
  actuator_tau: 0.005        # [s] motors are steppers: "the lower-level lag is small (a few ms)"
  wheel_quantum: 1.0         # [steps/s] the firmware takes integer steps/s (epuck.md, Packet)
  encoder_quantum: 1.0       # [steps] the step counters are integers (emulator odometry)
  wheel_noise: 0.0           # [steps/s] a stepper runs at the commanded rate: no speed noise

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
