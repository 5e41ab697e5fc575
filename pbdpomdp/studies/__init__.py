"""The studies layer of pbdpomdp: the thesis's experiments (§4.3-§4.6), each run and reported by
``pbdpomdp study NAME`` (see docs/architecture.md, "Layers").

* :mod:`.registry` — which studies exist, the order ``study all`` runs them in, and the contract
  every study module follows (``Config``, ``run``, ``TITLE``); start here.
* One module per study: :mod:`.exp1`, :mod:`.exp2`, :mod:`.exp3` (the search experiments),
  :mod:`.data` (importance of data), :mod:`.generalisation` (a moved socket), :mod:`.teachers`
  (the teachers' own statistics), :mod:`.toy2d` (the 2-D example of Fig. 4.7) and the sub-package
  :mod:`.connection` (the connection phase on the robot).
* :mod:`.common` — what every study uses: :mod:`~.common.search` (the search studies' rollout,
  conditions and policies; its compiled loop is :mod:`~.common.search_loop`), :mod:`~.common.runner` (parallel, resumable rollouts),
  :mod:`~.common.results` (search-study configs and results), :mod:`~.common.stats` (tests and
  findings), :mod:`~.common.report` (report.md) and :mod:`~.common.figures` (the PNG figures).
"""
