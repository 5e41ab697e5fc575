"""Persistence of :class:`~pbdpomdp.policy.gmm.GaussianMixture`: one ``.npz``, no pickle.

The file holds the arrays ``weights`` (K,), ``means`` (K, d), ``covariances`` (K, d, d) and a JSON
``header`` (format name and version, sizes, hyperparameters, convergence and JSON-able metadata);
it is loaded with ``allow_pickle=False``. ``GaussianMixture.save`` and ``GaussianMixture.load``
call these functions.
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from pbdpomdp._atomic import open_atomic
from pbdpomdp._npz import load_npz

if TYPE_CHECKING:
    from pbdpomdp.policy.gmm import GaussianMixture

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "hyperparameters", "load", "save"]

#: Name and version written into (and checked on loading) every saved mixture.
FORMAT_NAME = "pbdpomdp.GaussianMixture"
FORMAT_VERSION = 1


def hyperparameters(model: GaussianMixture) -> dict[str, Any]:
    """The constructor arguments saved with a model (its initial values are not: the model is fitted)."""
    return {
        "reg_covar": float(model.reg_covar),
        "tol": float(model.tol),
        "max_iter": int(model.max_iter),
        "n_init": int(model.n_init),
        "init_params": str(model.init_params),
        "kmeans_iter": int(model.kmeans_iter),
    }


def save(model: GaussianMixture, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None) -> None:
    """:meth:`GaussianMixture.save <pbdpomdp.policy.gmm.GaussianMixture.save>`: ``model`` written to ``path``."""
    model._check_fitted()
    meta = dict(model.metadata_ if metadata is None else metadata)
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "n_components": int(model.means_.shape[0]),
        "n_features": int(model.means_.shape[1]),
        "hyperparameters": hyperparameters(model),
        "converged": bool(model.converged_),
        "n_iter": int(model.n_iter_),
        "lower_bounds": [float(v) for v in model.lower_bounds_],
        "metadata": meta,
    }
    try:
        text = json.dumps(header, allow_nan=True)
    except (TypeError, ValueError) as error:
        raise ValueError(f"metadata must be JSON-serialisable: {error}") from None
    # atomically (a unique temporary file, then a rename): a crash mid-write leaves the old file or none
    with open_atomic(path) as handle:
        np.savez(
            handle,
            header=np.array(text),
            weights=model.weights_,
            means=model.means_,
            covariances=model.covariances_,
        )
    model.metadata_ = meta


def load(cls: type[GaussianMixture], path: str | os.PathLike) -> GaussianMixture:
    """:meth:`GaussianMixture.load <pbdpomdp.policy.gmm.GaussianMixture.load>`: the ``cls`` model saved at ``path``."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"policy file not found: {path}")
    members = load_npz(path, "mixture file (.npz)")  # a renamed .npy, text or a damaged zip: one clear line
    missing = {"header", "weights", "means", "covariances"} - set(members)
    if missing:
        raise ValueError(f"{path} is not a mixture file: missing member(s) {sorted(missing)}")
    try:
        header = json.loads(str(members["header"][()]))
    except (ValueError, TypeError, IndexError) as error:
        raise ValueError(f"{path}: corrupt JSON header: {error}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise ValueError(f"{path} is not a {FORMAT_NAME} file (format {header.get('format')!r})"
                         if isinstance(header, dict) else f"{path}: corrupt header")
    if header.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"{path} has format version {header.get('version')!r}; this pbdpomdp reads version {FORMAT_VERSION}"
        )
    try:
        hyper = dict(header["hyperparameters"])
        model = cls.from_parameters(members["weights"], members["means"], members["covariances"], **hyper)
        if model.means_.shape != (header["n_components"], header["n_features"]):
            raise ValueError("array shapes disagree with the header")
        model._set_fitted(
            model.weights_,
            model.means_,
            model.covariances_,
            converged=header["converged"],
            n_iter=header["n_iter"],
            lower_bounds=header["lower_bounds"],
            metadata=header.get("metadata", {}),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: invalid mixture parameters: {error}") from None
    return model
