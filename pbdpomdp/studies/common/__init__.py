"""What every study uses: the rollout runner, results and statistics, the report and the figures.

* :mod:`.runner` — runs independent rollouts in parallel (joblib or Dask), seeded per task key and
  stored one file per task (checksummed) so an interrupted study resumes;
* :mod:`.store_lock` — one pbdpomdp run per results folder (a lock file);
* :mod:`.results` — the search studies' shared ``Config`` base and ``SearchResults`` (tables, tests, saving);
* :mod:`.stats` — summaries, Mann-Whitney / Gehan tests with Holm's correction, the thesis's findings;
* :mod:`.report` — report.md (provenance, config, findings, sections, figures), written atomically;
* :mod:`.figures` — the PNG figures, one module per kind;
* :mod:`._selftest` — a tiny task for exercising the runner.
"""
