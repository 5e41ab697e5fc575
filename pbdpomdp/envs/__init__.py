"""envs layer of pbdpomdp (see ARCHITECTURE.md)."""
