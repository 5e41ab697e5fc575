"""Benchmark: one EM iteration of pbdpomdp's GaussianMixture against scikit-learn's, side by side.

Data: 150,000 x 7 points drawn from a random 12-component mixture; K = 80 components, both
libraries started from the same means, weights and precisions. Two measures per library:

* ``step``: one E-step + M-step called directly (scikit-learn's ``_e_step``/``_m_step``; ours is
  the fused kernel accumulation + parameter update, i.e. one iteration of ``_run_em``);
* ``fit``: ``(t(fit, max_iter=4) - t(fit, max_iter=1)) / 3``, the marginal cost of an iteration
  inside ``fit`` (so initialisation and final passes cancel out).

Run: ``/work/venv/bin/python benchmarks/bench_gmm.py [--n 150000] [--k 80] [--repeat 3]``.
"""
from __future__ import annotations

import argparse
import logging
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture as SkGaussianMixture

from pbdpomdp.policy import _kernels
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.policy.gmm_numerics import log_const


def make_data(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    centres = rng.normal(scale=3.0, size=(12, d))
    labels = rng.integers(0, 12, size=n)
    scales = rng.uniform(0.3, 1.5, size=(12, d))
    return centres[labels] + rng.normal(size=(n, d)) * scales[labels]


def best_of(repeat: int, func) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=150_000)
    parser.add_argument("--d", type=int, default=7)
    parser.add_argument("--k", type=int, default=80)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    warnings.simplefilter("ignore", ConvergenceWarning)
    logging.getLogger("pbdpomdp").setLevel(logging.ERROR)  # tol=0: "did not converge" is expected
    rng = np.random.default_rng(0)
    X = make_data(args.n, args.d, rng)
    means = X[rng.choice(args.n, args.k, replace=False)]
    weights = np.full(args.k, 1.0 / args.k)
    covariances = np.tile(np.cov(X.T) / 4.0, (args.k, 1, 1))
    precisions = np.linalg.inv(covariances)
    common = dict(means_init=means, weights_init=weights, precisions_init=precisions, tol=0.0)

    ours = GaussianMixture(args.k, max_iter=1, **common).fit(X)  # compiles the kernels
    sk = SkGaussianMixture(args.k, init_params="random_from_data", max_iter=1, random_state=0, **common).fit(X)

    # --- one iteration, called directly
    w = np.ones(args.n)

    def our_step() -> None:
        prec = ours.precisions_cholesky_
        ll, nk, s1, s2 = _kernels.em_accumulate(X, w, ours.means_, prec, log_const(ours.weights_, prec))
        nk = nk + 10 * np.finfo(float).eps
        shift = s1 / nk[:, None]
        cov = s2 / nk[:, None, None] - shift[:, :, None] * shift[:, None, :]
        cov[:, np.arange(args.d), np.arange(args.d)] += ours.reg_covar
        np.linalg.cholesky(cov)

    def sk_step() -> None:
        _, log_resp = sk._e_step(X)
        sk._m_step(X, log_resp)

    t_ours_step = best_of(args.repeat, our_step)
    t_sk_step = best_of(args.repeat, sk_step)

    # --- marginal cost of an iteration inside fit()
    def fit_time(make, iters: int) -> float:
        return best_of(1 if iters > 1 else args.repeat, lambda: make(iters).fit(X))

    def our_model(iters: int):
        return GaussianMixture(args.k, max_iter=iters, **common)

    def sk_model(iters: int):
        return SkGaussianMixture(args.k, init_params="random_from_data", max_iter=iters, random_state=0, **common)

    t_ours_fit = (fit_time(our_model, 4) - fit_time(our_model, 1)) / 3
    t_sk_fit = (fit_time(sk_model, 4) - fit_time(sk_model, 1)) / 3

    # same answer after 4 iterations
    a = GaussianMixture(args.k, max_iter=4, **common).fit(X)
    b = SkGaussianMixture(args.k, init_params="random_from_data", max_iter=4, random_state=0, **common).fit(X)
    agree = max(np.abs(a.means_ - b.means_).max(), np.abs(a.covariances_ - b.covariances_).max())

    print(f"EM iteration, N={args.n} d={args.d} K={args.k} (best of {args.repeat}, wall clock)")
    print(f"{'measure':<8} {'pbdpomdp':>14} {'scikit-learn':>14} {'speed-up':>9}")
    for name, ours_t, sk_t in (("step", t_ours_step, t_sk_step), ("fit", t_ours_fit, t_sk_fit)):
        print(f"{name:<8} {ours_t * 1e6:>11.0f} us {sk_t * 1e6:>11.0f} us {sk_t / ours_t:>8.1f}x")
    print(f"max |difference| of means/covariances after 4 iterations: {agree:.2e}")


if __name__ == "__main__":
    main()
