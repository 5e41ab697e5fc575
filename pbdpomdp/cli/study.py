"""`pbdpomdp study NAME`: run one of the thesis's studies (or all) and write its report.

Every study module in :data:`STUDIES` follows one contract: a frozen ``Config`` (thesis run counts
by default, ``Config.quick()`` for a smoke run), ``run(config, runner=None) -> Results`` and
``Results.save(out_dir)``. ``--runs F`` scales every condition's run count by the factor F (at least
one run each); ``--workers`` and ``--scheduler`` choose where rollouts run.
"""
from __future__ import annotations

import argparse
import importlib
import inspect
from pathlib import Path

#: study name -> module
#: (``study all`` runs them in this order: exp1 runs the teachers' protocol, which the teachers study
#: then reports on instead of simulating it again.)
STUDIES = {
    "exp1": "pbdpomdp.studies.exp1",
    "teachers": "pbdpomdp.studies.teachers",
    "toy2d": "pbdpomdp.studies.toy2d",
    "exp2": "pbdpomdp.studies.exp2",
    "exp3": "pbdpomdp.studies.exp3",
    "data": "pbdpomdp.studies.data",
    "generalisation": "pbdpomdp.studies.generalisation",
    "connection": "pbdpomdp.studies.connection",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("study", help="run a study of the thesis and write its report")
    parser.add_argument("name", choices=sorted(STUDIES) + ["all"], help="which study ('all' runs every one)")
    parser.add_argument("--runs", type=float, default=None, metavar="F",
                        help="scale every condition's run count by F (e.g. 0.2 or 2)")
    parser.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes (joblib)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run rollouts on a Dask cluster")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default ./pbdpomdp-study-NAME)")
    parser.add_argument("--quick", action="store_true", help="a small smoke run of the whole study")
    parser.set_defaults(func=run)


def make_config(module, quick: bool, runs: float | None):
    """The study's config: quick or default, with run counts scaled by ``runs``."""
    config = module.Config.quick() if quick else module.Config()
    if runs is not None:
        if not runs > 0:
            raise ValueError(f"--runs must be positive, got {runs}")
        if not hasattr(config, "scaled"):
            raise ValueError(f"study {module.__name__.rsplit('.', 1)[-1]} has no run counts to scale")
        config = config.scaled(runs)
    return config


def run_study(name: str, *, quick: bool = False, runs: float | None = None, workers: int = 1,
              scheduler: str | None = None, out: Path | None = None, progress: bool = True):
    """Run study ``name`` and save its results into ``out``; returns (results, files written)."""
    from pbdpomdp.studies.common.runner import Runner

    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; choose from {sorted(STUDIES)} or 'all'")
    module = importlib.import_module(STUDIES[name])
    config = make_config(module, quick, runs)
    out = Path(out) if out is not None else Path(f"pbdpomdp-study-{name}")
    bar = _progress_bar(name) if progress else None
    runner = Runner(workers=workers, scheduler=scheduler, store=out / "rollouts", progress=bar)
    if "runner" in inspect.signature(module.run).parameters:
        results = module.run(config, runner=runner)
    else:
        results = module.run(config)
    if bar is not None:
        bar.close()
    local = workers if scheduler is None else 1  # figures are drawn here, not on a cluster
    if "n_jobs" in inspect.signature(results.save).parameters:
        return results, results.save(out, n_jobs=local)
    return results, results.save(out)


def _progress_bar(name: str):
    from tqdm import tqdm

    class Bar:
        def __init__(self) -> None:
            self.bar = None

        def __call__(self, done: int, total: int) -> None:
            if self.bar is None:
                self.bar = tqdm(total=total, desc=name, unit="rollout")
            self.bar.n = done
            self.bar.refresh()

        def close(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return Bar()


def run(args: argparse.Namespace) -> int:
    if args.name != "all":
        _, files = run_study(args.name, quick=args.quick, runs=args.runs, workers=args.workers,
                             scheduler=args.scheduler, out=args.out)
        print(f"{args.name}: wrote {len(files)} files; report: {_report(files)}")
        return 0
    base = args.out if args.out is not None else Path("pbdpomdp-study-all")
    findings, links = [], []
    for name in STUDIES:
        results, files = run_study(name, quick=args.quick, runs=args.runs, workers=args.workers,
                                   scheduler=args.scheduler, out=base / name)
        found = getattr(results, "findings", None)
        findings.extend((found() if callable(found) else found) or [])
        links.append(f"- [{name}]({name}/report.md)")
        print(f"{name}: wrote {len(files)} files; report: {_report(files)}")
    from pbdpomdp.studies.common.report import write_report

    report = write_report(base, "All studies", [("Studies", "\n".join(links))], [],
                          {"studies": list(STUDIES), "quick": args.quick, "runs": args.runs}, 0, findings)
    print(f"all: report {report}")
    return 0


def _report(files) -> Path | None:
    return next((Path(f) for f in files if Path(f).name == "report.md"), None)
