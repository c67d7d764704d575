"""ballcatch: nonprehensile robotic ball catching in MuJoCo.

The reference implementation of "Dynamic Manipulation: Nonprehensile Ball Catching": stereo color
tracking, trajectory prediction, catch planning, computed-torque control and force/torque
balancing on a six-axis RX90B-class arm with a plate, in a MuJoCo simulation.
"""

__version__ = "0.1.0"
