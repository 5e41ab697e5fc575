"""pbdpomdp: learning haptic search policies from demonstrations in belief space (RL-PbD-POMDP)."""

__version__ = "0.1.0"
