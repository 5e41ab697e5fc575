"""`pbdpomdp study NAME`: run one of the thesis's studies (or all) and write its report.

The studies, their order in ``study all`` and the contract each module follows (``Config``,
``Config.quick()``, ``run(config, runner=None)``, ``results.save(out_dir)``) are in
:mod:`pbdpomdp.studies.registry`; this module only reads it. ``--runs F`` scales every condition's
run count by the factor F (at least one run each); ``--workers`` and ``--scheduler`` choose where
rollouts run.
"""
from __future__ import annotations

import argparse
import inspect
from pathlib import Path

from pbdpomdp.studies import registry


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("study", help="run a study of the thesis and write its report")
    parser.add_argument("name", choices=sorted(registry.names()) + ["all"], help="which study ('all' runs every one)")
    parser.add_argument("--runs", type=float, default=None, metavar="F",
                        help="scale every condition's run count by F (e.g. 0.2 or 2)")
    parser.add_argument("--workers", type=int, default=1, metavar="N",
                        help="local worker processes (joblib; 1 to 4 x the cores, -1: all cores)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run rollouts on a Dask cluster")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default ./pbdpomdp-study-NAME)")
    parser.add_argument("--quick", action="store_true", help="a small smoke run of the whole study")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="root seed of the study (default: the study's own, 0); `all`: of every study")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the report of a finished study in --out (an interrupted one resumes without it)")
    parser.set_defaults(func=run)


def run_study(name: str, *, quick: bool = False, runs: float | None = None, workers: int = 1,
              scheduler: str | None = None, out: Path | None = None, progress: bool = True,
              seed: int | None = None):
    """Run study ``name`` and save its results into ``out``; returns (results, files written).

    ``out`` is locked for the whole run: a second run into it is refused at once (FolderInUse)."""
    from pbdpomdp.studies.common.runner import Runner
    from pbdpomdp.studies.common.store_lock import hold_folder

    study = registry.get(name)
    config = study.config(quick, runs, seed)
    out = Path(out) if out is not None else Path(f"pbdpomdp-study-{name}")
    with hold_folder(out), Runner(workers=workers, scheduler=scheduler, store=out / "rollouts") as runner:
        bar = _progress_bar(name) if progress else None
        runner.progress = bar
        if "runner" in inspect.signature(study.run).parameters:
            results = study.run(config, runner=runner)
        else:
            results = study.run(config)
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


def _check(args: argparse.Namespace) -> None:
    """Every flag checked before any work: workers, runs, the output folder(s), the scheduler."""
    from pbdpomdp.cli import _checks

    args.workers = _checks.workers(args.workers)
    _checks.runs_factor(args.runs)
    base = args.out if args.out is not None else Path(f"pbdpomdp-study-{args.name}")
    folders = [base] + ([base / name for name in registry.all_names()] if args.name == "all" else [])
    for folder in folders:
        _checks.output_dir(folder)
        if (folder / "report.md").exists() and not args.overwrite:
            raise FileExistsError(f"--out {folder} holds a finished study (report.md); pass --overwrite "
                                  "to replace it, or choose another --out")
    _checks.scheduler(args.scheduler)


def run(args: argparse.Namespace) -> int:
    _check(args)
    if args.name != "all":
        _, files = run_study(args.name, quick=args.quick, runs=args.runs, workers=args.workers,
                             scheduler=args.scheduler, out=args.out, seed=args.seed)
        print(f"{args.name}: wrote {len(files)} files; report: {_report(files)}")
        return 0
    base = args.out if args.out is not None else Path("pbdpomdp-study-all")
    findings, links = [], []
    for name in registry.all_names():
        results, files = run_study(name, quick=args.quick, runs=args.runs, workers=args.workers,
                                   scheduler=args.scheduler, out=base / name, seed=args.seed)
        found = getattr(results, "findings", None)
        findings.extend((found() if callable(found) else found) or [])
        links.append(f"- [{name}]({name}/report.md)")
        print(f"{name}: wrote {len(files)} files; report: {_report(files)}")
    from pbdpomdp.studies.common.report import write_report

    report = write_report(base, "All studies", [("Studies", "\n".join(links))], [],
                          {"studies": list(registry.all_names()), "quick": args.quick, "runs": args.runs,
                           "seed": args.seed}, 0 if args.seed is None else args.seed, findings)
    print(f"all: report {report}")
    return 0


def _report(files) -> Path | None:
    return next((Path(f) for f in files if Path(f).name == "report.md"), None)
