"""io layer of pbdpomdp (see ARCHITECTURE.md)."""
