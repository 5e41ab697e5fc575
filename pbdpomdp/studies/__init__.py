"""studies layer of pbdpomdp (see docs/architecture.md, "Layers")."""
