"""`pbdpomdp study NAME`: run one of the thesis's studies (or all) and write its report.

The studies, their order in ``study all`` and the contract each module follows (``Config``,
``Config.quick()``, ``run(config, runner=None)``, ``results.save(out_dir)``) are in
:mod:`pbdpomdp.studies.registry`; this module only reads it. ``--runs F`` scales every condition's
run count by the factor F (at least one run each); ``--workers`` and ``--scheduler`` choose where
rollouts run. ``--seeds N`` runs N replicates of the study at seeds S, S+1, ..., S+N−1
(:mod:`pbdpomdp.studies.common.replicates`): each into ``OUT/seed-<s>/`` as ``--seed s`` would, then
the findings over the seeds into ``OUT/results.json`` and ``OUT/report.md``.
"""
from __future__ import annotations

import argparse
import contextlib
import inspect
import sys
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
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help="N replicates at seeds S..S+N-1, each into OUT/seed-<s>/, and their findings "
                             "over the seeds in OUT/report.md (a finished seed is read back, not rerun)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the report of a finished study in --out (an interrupted one resumes without it)")
    parser.set_defaults(func=run)


def run_study(name: str, *, quick: bool = False, runs: float | None = None, workers: int = 1,
              scheduler: str | None = None, out: Path | None = None, progress: bool = True,
              seed: int | None = None):
    """Run study ``name`` and save its results into ``out``; returns (results, files written).

    ``out`` is locked for the whole run: a second run into it is refused at once (FolderInUse). The
    results and report carry this process's provenance and the runner's notes on rollouts resumed
    from a store written under other provenance."""
    from pbdpomdp.studies.common.provenance import collect
    from pbdpomdp.studies.common.runner import Runner
    from pbdpomdp.studies.common.store_lock import hold_folder

    study = registry.get(name)
    config = study.config(quick, runs, seed)
    out = Path(out) if out is not None else Path(f"pbdpomdp-study-{name}")
    with hold_folder(out), Runner(workers=workers, scheduler=scheduler, store=out / "rollouts") as runner:
        bar = _progress_bar(name if seed is None else f"{name} seed {seed}") if progress else None
        runner.progress = bar
        if "runner" in inspect.signature(study.run).parameters:
            results = study.run(config, runner=runner)
        else:
            results = study.run(config)
        if bar is not None:
            bar.close()
        options = {"provenance": collect(runner.resumed_from)}
        if "n_jobs" in inspect.signature(results.save).parameters:
            options["n_jobs"] = workers if scheduler is None else 1  # figures are drawn here, not on a cluster
        return results, results.save(out, **options)


def run_replicates(names: list[str], outs: dict[str, Path], seeds: int, *, quick: bool = False,
                   runs: float | None = None, workers: int = 1, scheduler: str | None = None,
                   progress: bool = True, seed: int | None = None) -> dict:
    """``seeds`` replicates of each study of ``names`` (replicate r at the study's root seed + r), each
    into ``outs[name]/seed-<s>/`` by :func:`run_study`, then each study's findings over the seeds into
    ``outs[name]`` (results.json, report.md). Returns {name: [Replicate, ...]}.

    The seeds are the outer loop: one seed's studies share its teachers' protocol and learned policies
    (cached per process), and the worker processes (and their compiled kernels) serve every replicate.
    A replicate already finished in its folder (report.md and results of this version and config) is
    read back instead of rerun; one still unfinished resumes from its store. Every study folder is
    locked for the whole run."""
    from pbdpomdp.studies.common.provenance import collect
    from pbdpomdp.studies.common.replicates import load_replicate, replicate_folder, replicate_seeds, write_aggregate
    from pbdpomdp.studies.common.store_lock import hold_folder

    studies = {name: registry.get(name) for name in names}
    roots = {name: study.config(quick, runs, seed).seed for name, study in studies.items()}
    by_seed = {name: replicate_seeds(roots[name], seeds) for name in names}
    done: dict[str, list] = {name: [] for name in names}
    with contextlib.ExitStack() as held:
        for name in names:
            held.enter_context(hold_folder(outs[name]))
        for r in range(seeds):
            for name, study in studies.items():
                s = by_seed[name][r]
                folder = replicate_folder(outs[name], s)
                config = study.config(quick, runs, s).to_json()
                replicate = load_replicate(folder, s, config)
                if replicate is None:
                    run_study(name, quick=quick, runs=runs, workers=workers, scheduler=scheduler, out=folder,
                              progress=progress, seed=s)
                    replicate = load_replicate(folder, s, config)
                else:
                    print(f"{name} seed {s}: finished in {folder}, read back", file=sys.stderr)
                    for note in replicate.resumed_from:
                        print(f"{name}: {note}", file=sys.stderr)
                done[name].append(replicate)
        for name, study in studies.items():
            base = study.config(quick, runs, seed).to_json()
            write_aggregate(outs[name], study.title, name, done[name], base, collect())
    return done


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
    """Every flag checked before any work: workers, runs, seeds, the output folder(s), the scheduler."""
    from pbdpomdp.cli import _checks

    args.workers = _checks.workers(args.workers)
    _checks.runs_factor(args.runs)
    if args.seeds is not None:
        from pbdpomdp.studies.common.replicates import replicate_seeds

        replicate_seeds(0 if args.seed is None else args.seed, args.seeds)  # a bad --seeds: one line, no work
    base = args.out if args.out is not None else Path(f"pbdpomdp-study-{args.name}")
    folders = [base] + ([base / name for name in registry.all_names()] if args.name == "all" else [])
    for folder in folders:
        _checks.output_dir(folder)
        if (folder / "report.md").exists() and not args.overwrite:
            what = "study (report.md)" if args.seeds is None else "study or its seeds' summary (report.md)"
            raise FileExistsError(f"--out {folder} holds a finished {what}; pass --overwrite to replace it, "
                                  "or choose another --out")
    _checks.scheduler(args.scheduler)


def run(args: argparse.Namespace) -> int:
    _check(args)
    base = args.out if args.out is not None else Path(f"pbdpomdp-study-{args.name}")
    options = dict(quick=args.quick, runs=args.runs, workers=args.workers, scheduler=args.scheduler, seed=args.seed)
    if args.seeds is not None:
        names = list(registry.all_names()) if args.name == "all" else [args.name]
        outs = {name: base / name for name in names} if args.name == "all" else {args.name: base}
        done = run_replicates(names, outs, args.seeds, **options)
        for name in names:
            print(f"{name}: {args.seeds} seeds; report: {outs[name] / 'report.md'}")
        if args.name == "all":
            print(f"all: report {_all_report(base, names, done, args)}")
        return 0
    if args.name != "all":
        _, files = run_study(args.name, out=args.out, **options)
        print(f"{args.name}: wrote {len(files)} files; report: {_report(files)}")
        return 0
    findings, links = [], []
    for name in registry.all_names():
        results, files = run_study(name, out=base / name, **options)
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


def _all_report(base: Path, names: list[str], done: dict, args: argparse.Namespace) -> Path:
    """``base/report.md``: every study's findings over the seeds in one table, and links."""
    from pbdpomdp.studies.common.replicates import aggregate, aggregate_markdown
    from pbdpomdp.studies.common.report import write_report

    from pbdpomdp.studies.common.provenance import collect

    aggregates = [a for name in names for a in aggregate(done[name])]
    notes = [note for name in names for r in done[name] for note in r.resumed_from]
    links = "\n".join(f"- [{name}]({name}/report.md)" for name in names)
    seeds = sorted({r.seed for name in names for r in done[name]})
    return write_report(base, f"All studies: {args.seeds} seeds",
                        [(f"Findings of the thesis over {args.seeds} seeds", aggregate_markdown(aggregates)),
                         ("Studies", links)], [],
                        {"studies": names, "quick": args.quick, "runs": args.runs, "seed": args.seed,
                         "seeds": args.seeds}, seeds[0], None, metadata={"seeds": ", ".join(map(str, seeds))},
                        provenance=collect(notes))


def _report(files) -> Path | None:
    return next((Path(f) for f in files if Path(f).name == "report.md"), None)
