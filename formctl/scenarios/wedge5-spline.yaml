# wedge5-spline — beyond the paper: five robots in a V (wedge) behind the leader, along a smooth
# spline through waypoints, each robot under its own harmonic disturbances and a constant bias
# (e.g. a weaker motor), controller of eq. (13).
# Units: metres, seconds, radians, hertz. `formctl schema` prints every field with its default.
name: wedge5-spline
description: Five robots in a wedge along a spline, per-robot disturbances with bias.
seed: 7                      # seed of the pose-noise generator

time:
  duration: 60.0             # length of the run [s]
  dt: 0.01                   # control period [s]
  settle: 20.0               # start-up transient left out of the verdict [s]
  substeps: 2                # sub-intervals of a period on which m(t) is held (arcs are exact)

trajectory:
  kind: spline               # C2 cubic spline through the points
  points:                    # waypoints [x, y] [m]
    - [0.0, 0.0]
    - [1.0, 0.3]
    - [2.0, -0.2]
    - [3.0, 0.4]
    - [4.0, 0.0]
  speed: 0.05                # speed of the target point along the path [m/s]

formation:
  kind: wedge                # followers alternate left/right in a V behind the leader
  robots: 5                  # leader + 4 followers
  spacing: 0.2               # distance from the leader of the first pair, step between pairs [m]
  angle: 45.0                # half-angle of the V [deg]

disturbance:
  scale: 1.0                 # multiplier of every term
  robots:                    # one entry per robot
    - v: {harmonics: [{amplitude: 0.030, frequency: 0.10, phase: 0.0}]}
      omega: {harmonics: [{amplitude: 0.40, frequency: 0.07, phase: 1.0}]}
    - v: {bias: 0.010, harmonics: [{amplitude: 0.025, frequency: 0.12, phase: 1.5}]}
      omega: {harmonics: [{amplitude: 0.35, frequency: 0.08, phase: 2.0}]}
    - v: {harmonics: [{amplitude: 0.030, frequency: 0.09, phase: 3.0}]}
      omega: {bias: -0.10, harmonics: [{amplitude: 0.40, frequency: 0.06, phase: 0.5}]}
    - v: {bias: -0.010, harmonics: [{amplitude: 0.020, frequency: 0.11, phase: 4.0}]}
      omega: {harmonics: [{amplitude: 0.30, frequency: 0.09, phase: 3.5}]}
    - v: {harmonics: [{amplitude: 0.035, frequency: 0.10, phase: 5.0}]}
      omega: {bias: 0.10, harmonics: [{amplitude: 0.45, frequency: 0.07, phase: 4.5}]}

controller:
  A: [0.5, 0.5, 1.5]         # diagonal of A [1/s] (eq. 13)
  mu: 0.05                   # fast-contour parameter [s] (eq. 13)
  adaptive: true             # `formctl run` adds the baseline without Theta
  feedforward: true          # reference velocity in F, heading steered toward the lane
  differentiator:
    kind: lowpass            # difference | lowpass | tracking
    tau: 0.03                # filter time constant [s]

sensing:
  noise_xy: 0.0005           # position noise std [m]
  noise_psi: 0.003           # heading noise std [rad]

criteria:
  formation_error_pct: 5.0   # max formation error [% of spacing]
  path_deviation_m: 0.01     # max deviation from each robot's lane [m]
