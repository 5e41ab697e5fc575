"""The wrench policy pi_theta2 (§4.4, §4.5.1): angular velocity from the sensed wrench.

A mixture over [omega (3, rad/s), phi (6: N, N m)] whose conditional pi(omega | phi) (GMR) gives the
angular velocity during the insertion, sampled as in the chapter (or its expectation).
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from pbdpomdp.policy.control import _check_vector
from pbdpomdp.policy.gmm import GaussianMixture

__all__ = ["WrenchPolicy", "WRENCH_POLICY_TAG"]

#: Metadata tag of saved wrench policies.
WRENCH_POLICY_TAG = "pbdpomdp.WrenchPolicy"


class WrenchPolicy:
    """pi_theta2: angular velocity from the sensed wrench, GMR of omega on phi (§4.4, §4.5.1).

    Parameters
    ----------
    model : GaussianMixture
        Fitted mixture over [omega (3), phi (6)] (rad/s; N, N m).
    metadata : mapping, optional
        JSON-able description stored by :meth:`save`.
    """

    ANGULAR, WRENCH = (0, 1, 2), (3, 4, 5, 6, 7, 8)

    def __init__(self, model: GaussianMixture, *, metadata: Mapping[str, Any] | None = None) -> None:
        if not isinstance(model, GaussianMixture) or not hasattr(model, "means_") or model.n_features_in_ != 9:
            raise ValueError("model must be a GaussianMixture fitted on [omega (3), phi (6)] (9 columns)")
        self.model = model
        self.metadata = dict(metadata or {})

    def conditional(self, wrench: np.ndarray):
        """pi(omega | phi) at one wrench (6,): a GMRConditional with N = 1."""
        return self.model.condition(self.WRENCH, _check_vector(wrench, 6, "wrench")[None, :])

    def expected(self, wrench: np.ndarray) -> np.ndarray:
        """E[omega | phi], (3,) rad/s."""
        return self.conditional(wrench).expectation()[0]

    def sample(self, wrench: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """omega ~ pi(omega | phi), (3,) rad/s (the chapter samples the conditional)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a np.random.Generator, got {type(rng).__name__}")
        result = self.conditional(wrench)
        weights = result.weights[0]
        k = int(rng.choice(weights.size, p=weights / weights.sum()))
        return rng.multivariate_normal(result.means[0, k], result.covariances[k])

    def save(self, path: str | os.PathLike) -> None:
        """Write the policy to ``path`` (.npz + JSON, no pickle)."""
        self.model.save(path, metadata={"policy": WRENCH_POLICY_TAG, "info": self.metadata})

    @classmethod
    def load(cls, path: str | os.PathLike) -> "WrenchPolicy":
        """Read a policy written by :meth:`save`."""
        model = GaussianMixture.load(path)
        if model.metadata_.get("policy") != WRENCH_POLICY_TAG:
            raise ValueError(f"{path} holds a mixture but not a WrenchPolicy")
        return cls(model, metadata=model.metadata_.get("info", {}))
