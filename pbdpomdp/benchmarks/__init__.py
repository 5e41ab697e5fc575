"""Benchmarks run by `pbdpomdp bench ...`: each measures us and our peers side by side in one run."""
