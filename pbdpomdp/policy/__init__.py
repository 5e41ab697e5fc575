"""policy layer of pbdpomdp (see ARCHITECTURE.md)."""
