"""ballcatch: nonprehensile robotic ball catching in MuJoCo.

The reference implementation of "Dynamic Manipulation: Nonprehensile Ball Catching": stereo color
tracking, trajectory prediction, catch planning, computed-torque control and force/torque
balancing on a six-axis arm with a plate (RX90B or TX90 class, or a model folder of your own),
in a MuJoCo simulation.
"""

__version__ = "0.1.0"
