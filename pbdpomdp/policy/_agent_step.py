"""The search agent's step (Fig. 4.12) as one kernel composed of its components' kernels.

:meth:`SearchAgent.act <pbdpomdp.policy.control.SearchAgent.act>` runs :func:`step` when the filter,
the policy and the controller each have a kernel (their ``kernel()`` is not None: the one rule), and
the studies' fused rollout (:mod:`pbdpomdp.studies.common.rollout`) runs the same :func:`step` in its
compiled loop, so the two agree by construction. The step is:

1. the point-mass filter's predict and update (:mod:`pbdpomdp.estimation._pmf_step`);
2. its compressed belief, moved into the socket frame: ``b`` (4,) [x, y, z (m), H (nats)];
3. the policy's direction: Greedy, Spiral, noisy Greedy (:mod:`pbdpomdp.policy._baseline_kernels`)
   or the GMM's GMR with Eq. 4.5.2-4.5.3 (:func:`pbdpomdp.policy._kernels.gmr_direction`);
4. the controller's command (:mod:`pbdpomdp.policy._control_kernels`).

It returns to Python for what needs Python, then is called again from the returned phase:
NEED_TABLE (a feature's first likelihood table: resume at PHASE_UPDATE), RECOVER (the filter's
recovery, scipy: resume at PHASE_BELIEF), ERROR (``detail[0]`` is one of the ``BAD_*`` codes: the Python
code raises ValueError). A policy's random draws come in ``normal``: one standard normal triple of its
generator per step (the noisy Greedy's perturbation, the GMM's new mode).

Arguments: ``filt`` = (state, model, params) of :mod:`~pbdpomdp.estimation._pmf_step` and the motion
noise q (m²/m); ``velocity`` (3,) m/s, ``dt`` s (negative: no prediction), ``feature``, ``wrench`` (6,)
of the observation; ``socket`` (3,) m the socket position; ``kind, pparams, pstate, perturbation`` the
policy's :class:`~pbdpomdp.policy.base.PolicyKernel` and ``normal`` (3,) its standard normal triple for
this step; ``gmm`` its conditioning arrays (empty for the baselines); ``cparams, cstate`` the
controller's; outputs ``b`` (4,), ``belief`` (8,) (the filter kernel's belief output), ``direction``
(3,), ``command`` (3,) m/s; ``current`` (3,) the direction followed, updated.
"""
from __future__ import annotations

import math

from numba import njit

from pbdpomdp.estimation import _pmf_step as S
from pbdpomdp.policy import _baseline_kernels as BK
from pbdpomdp.policy import _control_kernels as CK
from pbdpomdp.policy import _kernels as PK

DONE, NEED_TABLE, RECOVER, ERROR = 0, 1, 2, 4
PHASE_START, PHASE_UPDATE, PHASE_BELIEF, PHASE_COMMAND = 0, 1, 2, 3
BAD_DIRECTION, NO_MASS, NOT_POSITIVE_DEFINITE = 1, 2, 3
MESSAGES = {
    BAD_DIRECTION: "direction must be a finite (3,) vector",
    NO_MASS: "pdf has no mass to compress",
    NOT_POSITIVE_DEFINITE: "covariance must be positive definite",
}


@njit(cache=True)
def policy_direction(kind, b, current, pparams, pstate, perturbation, normal, gmm, out, detail):
    """The policy's direction for ``b`` into ``out``: DONE or ERROR."""
    if kind == BK.KIND_GMM:
        mean_in, prec_chol_in, log_const, mean_out, gain, weights, means, alpha = gmm
        ok = PK.gmm_step(b, current, pparams[0], mean_in, prec_chol_in, log_const, mean_out, gain, weights, means,
                         alpha, normal, pstate, out)
    elif kind == BK.KIND_GREEDY:
        ok = BK.greedy_direction(b, out)
    elif kind == BK.KIND_SPIRAL:
        ok = BK.spiral_direction(b, pparams, pstate, out)
    else:
        ok = BK.noisy_greedy_direction(b, pparams, perturbation, normal, out)
    if not ok:
        detail[0] = BAD_DIRECTION
        return ERROR
    return DONE


@njit(cache=True)
def step(phase, filt, noise_per_metre, velocity, dt, feature, wrench, socket, kind, pparams, pstate, perturbation,
         normal, gmm, cparams, cstate, b, belief, current, direction, command, detail):
    """One agent step from ``phase`` (module docstring); a status code."""
    state, model, params = filt
    if phase == PHASE_START:
        if dt >= 0.0:
            dx, dy, dz = velocity[0] * dt, velocity[1] * dt, velocity[2] * dt
            variance = noise_per_metre * math.sqrt(dx * dx + dy * dy + dz * dz)
            S.predict(state, model, params, dx, dy, dz, variance)
        phase = PHASE_UPDATE
    if phase == PHASE_UPDATE:
        status = S.update(state, model, params, feature)
        if status == S.NEED_TABLE:
            return NEED_TABLE
        if status == S.UNEXPLAINED:
            return RECOVER
        phase = PHASE_BELIEF
    if phase == PHASE_BELIEF:
        status = S.belief(state, model, params, belief)
        if status != S.BELIEF_OK:
            detail[0] = NO_MASS if status == S.NO_MASS else NOT_POSITIVE_DEFINITE
            return ERROR
        for a in range(3):
            b[a] = belief[a] - socket[a]
        b[3] = belief[3]
        status = policy_direction(kind, b, current, pparams, pstate, perturbation, normal, gmm, direction, detail)
        if status != DONE:
            return status
    for a in range(3):
        if not math.isfinite(direction[a]):
            detail[0] = BAD_DIRECTION
            return ERROR
        current[a] = direction[a]
    CK.command(direction, wrench, feature, b[0:3], cparams, cstate, command)
    return DONE
