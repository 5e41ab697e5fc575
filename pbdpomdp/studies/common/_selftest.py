"""A tiny task for exercising :mod:`pbdpomdp.studies.common.runner` (its tests and `--quick` smoke runs)."""
from __future__ import annotations

import time

import numpy as np


def noisy_sum(params: dict, rng: np.random.Generator) -> dict:
    """Sum of ``params["n"]`` normal draws; sleeps ``params.get("sleep", 0)`` s to simulate work."""
    time.sleep(float(params.get("sleep", 0.0)))
    return {"value": float(rng.normal(size=int(params["n"])).sum())}
