# cargo3 — the paper's column3 run as cargo transport: three e-pucks in a column along the
# sinusoid, the last one dragging a 100 g box on an 8 cm tether, on the physics backend (MuJoCo).
# Nothing in the controller knows about the box: its drag (μ m g = 0.29 N at μ = 0.3) is one of
# the paper's "unknown loads", which the fast contour Θ meets as a disturbance of v and ω.
# No model (1) disturbance is added: everything the robots meet here comes from physics.
# Units: metres, seconds, radians, hertz, kilograms. `formctl schema` prints every field.
name: cargo3
description: Three robots in column along a sinusoid, the last dragging a 100 g box on a tether (physics).
seed: 1

time:
  duration: 60.0
  dt: 0.01
  settle: 20.0
  substeps: 2

trajectory:
  kind: sinusoid
  amplitude: 0.25
  wavelength: 2.0
  length: 6.0
  speed: 0.06

formation:
  kind: column
  robots: 3
  spacing: 0.2

disturbance:
  scale: 0.0                 # no model (1) disturbance: the load is physical

controller:
  A: [0.5, 0.5, 1.5]
  mu: 0.05
  differentiator:
    kind: lowpass
    tau: 0.03

sensing:
  noise_xy: 0.0005
  noise_psi: 0.003

physics:
  enabled: true              # `formctl run` uses the physics backend (--backend sim overrides)
  friction: 1.0              # floor (rubber tyre on a table)
  cargo:
    mode: tether             # tether: dragged behind; push: ahead of the robot
    robot: -1                # the last robot of the column
    mass: 0.1                # [kg]
    size: [0.06, 0.06, 0.03] # [m]
    friction: 0.3            # box on the floor
    length: 0.08             # rope [m]
