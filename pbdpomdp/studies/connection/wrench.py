"""π_θ2, the insertion's wrench policy, learned from the teachers' socket-A trials (§4.5.1, §4.4)."""
from __future__ import annotations

import logging

import numpy as np

from pbdpomdp.studies.connection.rollouts import _SAMPLE_WIDTH
from pbdpomdp.studies.connection.settings import ConnectionSettings

log = logging.getLogger(__name__)


def wrench_demonstrations(records: list[dict]):
    """A DemoSet of the recorded contact samples of teachers' trials (rows of :func:`teacher_rollout`)."""
    from pbdpomdp.io.dataset import Demonstration, DemoSet

    demos = []
    for r in records:
        rows = np.asarray(r.get("samples") or [], dtype=float).reshape(-1, _SAMPLE_WIDTH)
        if len(rows) == 0:
            continue
        demos.append(Demonstration(time=rows[:, 0], velocity=rows[:, 1:4], angular_velocity=rows[:, 4:7],
                                   wrench=rows[:, 7:13], feature=rows[:, 13].astype(np.int64),
                                   meta={"teacher": r["teacher"], "group": r["group"], "socket": "A",
                                         "trial": r["trial"], "success": bool(r["connected"]),
                                         "source": "simulated-teacher/handheld-socket"}))
    return DemoSet(demos, {"source": "pbdpomdp.studies.connection", "kind": "contact samples"})


def learn_pi_theta2(records: list[dict], settings: ConnectionSettings, seed: int):
    """π_θ2 (:class:`~pbdpomdp.policy.wrench.WrenchPolicy`) from the teachers' socket-A contact samples,
    or None when there are too few samples (logged)."""
    from pbdpomdp.policy.learn import LearnConfig, learn_wrench_policy

    demos = wrench_demonstrations(records)
    total = sum(len(d) for d in demos)
    if total < 10 * settings.wrench_components:
        log.warning("only %d contact samples from the teachers: no wrench policy, the orientation is held", total)
        return None
    config = LearnConfig(n_components=settings.wrench_components, subsample=max(1, total // 20_000))
    return learn_wrench_policy(demos, rng=np.random.default_rng(np.random.SeedSequence([seed, 4, 5, 1])),
                               config=config)
