"""rollerctl: whole-hand QP controller for the three-finger roller grasper, over Zenoh."""

__version__ = "0.1.0"
