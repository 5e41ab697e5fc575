"""studies layer of pbdpomdp (see ARCHITECTURE.md)."""
