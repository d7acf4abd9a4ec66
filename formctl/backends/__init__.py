"""Backends turn commands (v, ω) into motion and report measured poses: the simulator (the
paper's /gazebo node) and the serial e-puck driver (the paper's /epuck node)."""
