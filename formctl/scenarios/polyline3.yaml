# polyline3 — the paper's piecewise-linear case: three robots in a column, 0.2 m apart, along
# straight segments between waypoints, same disturbances and controller as column3 (eq. 13).
# The paper reports the steady-regime deviations "qualitatively identical" to the sinusoid's.
# Units: metres, seconds, radians, hertz. `formctl schema` prints every field with its default.
name: polyline3
description: Three robots in column along a piecewise-linear path under harmonic disturbances.
seed: 1                      # seed of the pose-noise generator: same seed, same bytes out

time:
  duration: 60.0             # length of the run [s]
  dt: 0.01                   # control period [s] (100 Hz)
  settle: 20.0               # start-up transient left out of the verdict [s]
  substeps: 2                # sub-intervals of a period on which m(t) is held (arcs are exact)

trajectory:
  kind: polyline             # sinusoid | polyline | spline
  points:                    # waypoints [x, y] [m]
    - [0.0, 0.0]
    - [1.2, 0.0]
    - [2.0, 0.8]
    - [3.2, 0.8]
    - [4.0, 0.0]
  corner_radius: 0.15        # corners rounded by arcs of this radius [m] (a unicycle cannot
                             # turn on the spot while moving; the arcs are the prescribed path)
  speed: 0.06                # speed of the target point along the path [m/s]

formation:
  kind: column               # column | line | wedge | custom
  robots: 3                  # leader + 2 followers
  spacing: 0.2               # distance between neighbours along the path [m]

# robots: per-robot body and initial pose; omitted here, so all three are e-puck2s
# (wheel radius 20.5 mm, axle 53 mm, 1000 steps/rev, |wheel| <= 1000 steps/s) starting on
# their references.

disturbance:                 # m_i(t) of model (1): wheel slip, load, battery
  scale: 1.0                 # multiplier of every term (swept by `formctl sweep scale=...`)
  robots:                    # one entry per robot: bias + harmonics per channel
    - v:                     # on the linear velocity [m/s]
        harmonics: [{amplitude: 0.035, frequency: 0.10, phase: 0.0}]
      omega:                 # on the angular velocity [rad/s]
        harmonics: [{amplitude: 0.45, frequency: 0.07, phase: 1.0}]
    - v:
        harmonics: [{amplitude: 0.035, frequency: 0.10, phase: 2.1}]
      omega:
        harmonics: [{amplitude: 0.45, frequency: 0.07, phase: 3.1}]
    - v:
        harmonics: [{amplitude: 0.035, frequency: 0.10, phase: 4.2}]
      omega:
        harmonics: [{amplitude: 0.45, frequency: 0.07, phase: 5.2}]

controller:
  A: [0.5, 0.5, 1.5]         # diagonal of A in F = A(x_r - x) [1/s] (eq. 13)
  mu: 0.05                   # small parameter of the fast contour (12) [s] (eq. 13)
  law: adaptive              # adaptive (Theta, eq. 12) | integral | none; `formctl run` adds the baseline
  feedforward: true          # add the reference velocity to F and steer toward the lane
  differentiator:
    kind: lowpass            # difference | lowpass | tracking
    tau: 0.03                # filter time constant [s]

sensing:                     # the navigation system (overhead camera in the paper)
  noise_xy: 0.0005           # position noise std [m]
  noise_psi: 0.003           # heading noise std [rad]

criteria:                    # the paper's claims, checked for t >= time.settle
  formation_error_pct: 5.0   # max formation error [% of spacing]
  path_deviation_m: 0.01     # max deviation from the path [m]
