"""Inverse kinematics of the LWR4 for the start posture of an episode.

Damped least squares on the site Jacobian J(q) (6 × 7) of the plug frame, with the redundancy (one
degree of freedom) resolved toward a nominal elbow-up posture q_n:

    Δq = J⁺ e + (I − J⁺ J) k (q_n − q),   J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹,

where e = [p* − p, ½ vee(R* Rᵀ − R R*ᵀ)] is the position and orientation error; q is kept inside
the joint limits minus a margin.
"""
from __future__ import annotations

import mujoco
import numpy as np

from .model import JOINT_LIMITS

__all__ = ["NOMINAL_POSTURE", "solve_ik", "orientation_error"]

#: Nominal elbow-up posture (rad) used as the IK's null-space target and the posture controller's.
NOMINAL_POSTURE = np.array([0.0, 0.5, 0.0, -1.5, 0.0, -0.4, 0.0])


def orientation_error(rotation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """½ vee(R_r Rᵀ − R R_rᵀ): rotation vector (3,) taking R to R_r, exact for small angles, rad."""
    e = reference @ rotation.T
    return 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])


def solve_ik(model: mujoco.MjModel, data: mujoco.MjData, site: str, position: np.ndarray,
             rotation: np.ndarray | None = None, q_init: np.ndarray | None = None,
             q_nominal: np.ndarray | None = None, tolerance: float = 1e-6,
             max_iterations: int = 300, limit_margin: float = 0.05) -> np.ndarray:
    """Joint angles (7,) placing ``site`` at ``position`` (3,) m with orientation ``rotation`` (3, 3).

    Parameters
    ----------
    model, data : MuJoCo model and a scratch data (its qpos is overwritten).
    site : str
        Site name (the plug centre).
    position : (3,) array
        Target position in the world (wall) frame, m.
    rotation : (3, 3) array, optional
        Target orientation; default the identity (plug aligned with the wall frame).
    q_init, q_nominal : (7,) arrays, optional
        Start of the iteration and the null-space target (default :data:`NOMINAL_POSTURE`).

    Returns
    -------
    (7,) array
        Joint angles, rad.

    Raises
    ------
    ValueError
        If ``position`` is not reachable to within 0.5 mm and 0.01 rad.
    """
    target = np.asarray(position, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"position must be a finite (3,) array, got {position!r}")
    reference = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    nominal = NOMINAL_POSTURE if q_nominal is None else np.asarray(q_nominal, dtype=float)
    q = (nominal if q_init is None else np.asarray(q_init, dtype=float)).copy()
    site_id = model.site(site).id
    limits = np.asarray(JOINT_LIMITS) - limit_margin
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    error = np.full(6, np.inf)
    for _ in range(max_iterations):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        p = data.site_xpos[site_id]
        r = data.site_xmat[site_id].reshape(3, 3)
        error = np.concatenate([target - p, orientation_error(r, reference)])
        if np.linalg.norm(error[:3]) < tolerance and np.linalg.norm(error[3:]) < 10 * tolerance:
            break
        mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
        jac = np.vstack([jacp, jacr])[:, :7]
        pinv = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), np.eye(6))
        step = pinv @ error + (np.eye(7) - pinv @ jac) @ (0.2 * (nominal - q))
        norm = np.linalg.norm(step)
        if norm > 0.2:
            step *= 0.2 / norm
        q = np.clip(q + step, -limits, limits)
    if np.linalg.norm(error[:3]) > 5e-4 or np.linalg.norm(error[3:]) > 1e-2:
        raise ValueError(f"position {target.tolist()} is not reachable by the arm (residual {error.round(4).tolist()})")
    return q
