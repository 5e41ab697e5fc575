"""The connection study's policies: GMM and Q-EM learned once and cached (:func:`policies_for`), the
baselines, and the connection phase's Spiral (:func:`connection_spiral`)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from pbdpomdp.studies.connection.settings import Config, ConnectionSettings
from pbdpomdp.studies.common.search import baseline_policies, learned_policies
from pbdpomdp.world import World


def _policy_files(cache: Path, config: Config) -> dict[str, Path]:
    tag = f"seed{config.seed}-trials{config.trials_per_socket}-{config.weight_rescaling}-em{config.em_samples}"
    return {"GMM": cache / f"gmm-{tag}.npz", "Q-EM": cache / f"qem-{tag}.npz"}


def cached_policies(cache: Path | None, config: Config) -> dict[str, Any] | None:
    """GMM and Q-EM read from ``cache`` (.npz written by :func:`policies_for`), or None if absent."""
    from pbdpomdp.policy.control import GMMPolicy

    if cache is None:
        return None
    files = _policy_files(Path(cache), config)
    if not all(f.is_file() for f in files.values()):
        return None
    return {name: GMMPolicy.load(f) for name, f in files.items()}


def policies_for(config: Config, learned: dict[str, Any] | None = None, n_jobs: int = 1,
                 cache: Path | None = None) -> dict[str, Any]:
    """The configured policies: GMM and Q-EM from ``learned``, else from ``cache`` (a folder of .npz
    policies saved by an earlier run with the same learning settings), else learned on socket-A data
    with the teachers' protocol on ``n_jobs`` processes (and saved to ``cache``); Greedy and Spiral.

    The cached files are named by what :func:`learned_policies` takes (seed, trials, weight rescaling,
    EM samples): after a change to the learning code, delete ``cache`` (the output folder's
    ``policies/``) to relearn."""
    needs_learning = any(p in ("GMM", "Q-EM") for p in config.policies)
    if needs_learning and (learned is None or not {"GMM", "Q-EM"} & set(learned)):
        learned = cached_policies(cache, config)
    if needs_learning and (learned is None or not {"GMM", "Q-EM"} & set(learned)):
        # Learned once per process and shared with the search-phase studies (``study all``); n_jobs
        # only sets how the teachers' protocol runs, if it has not run in this process yet.
        learned = learned_policies(config.seed, config.trials_per_socket, n_jobs=n_jobs,
                                   weight_rescaling=config.weight_rescaling, em_samples=config.em_samples)
        if cache is not None:
            Path(cache).mkdir(parents=True, exist_ok=True)
            for name, path in _policy_files(Path(cache), config).items():
                learned[name].save(path)  # atomic (pbdpomdp._atomic): no fixed temporary name
    baselines = baseline_policies()
    out = {}
    for name in config.policies:
        source = baselines if name in baselines else learned
        if name not in source:
            raise ValueError(f"learned must supply the {name!r} policy")
        out[name] = source[name]
    return out


def connection_spiral(socket: str, settings: ConnectionSettings):
    """The industrial spiral search for the holes (§4.2.1) on ``socket``'s face.

    Two things differ from the search phase's Spiral (:func:`~pbdpomdp.studies.common.search.baseline_policies`):
    the pitch is ``settings.spiral_pitch`` (3 mm), below the 4-5 mm band a turn sweeps with the pins'
    rounded ends (they drop into holes they pass within ~2 mm of; the search phase's 2 cm pitch, made
    to sweep a socket face, passes between the holes), and the belief counts as "on the surface" up to
    5 mm above the socket's face (the Spiral otherwise waits for x̂ <= 5 mm, which a plug on socket A's
    1 cm-proud or socket C's 5 cm-proud face never reaches, and heads for the socket centre below the
    face as Greedy does).
    """
    from pbdpomdp.policy.baselines import SpiralPolicy

    world = World.default(socket)
    face = world.socket_face_x - world.socket_position[0]
    return SpiralPolicy(pitch=settings.spiral_pitch, wall_tolerance=face + 0.005)
