"""`pbdpomdp teachers` and `pbdpomdp import`: make and read demonstration data sets (§4.3.1).

* ``pbdpomdp teachers --out DIR [--format ros1|ros2|npz] [--storage sqlite3|mcap] [--seed S] [--trials N] [--jobs N]``
  runs the protocol of the simulated teachers (:func:`pbdpomdp.protocol.run_protocol`: ten
  teachers, two groups, 15 trials per socket each, 300 trials) and writes one bag per trial plus
  ``index.json`` (ros1/ros2), or one DemoSet file ``DIR/teachers.npz`` (npz). ``--jobs`` (or
  ``--workers``) worker processes run the simulation and write the bags.
* ``pbdpomdp import BAG_OR_DIR... --out FILE.npz [--wrench-topic T] [--pose-topic T] [--twist-topic T]
  [--socket A|B|C] [--on-gap split|cut|error] [--workers N] ...`` imports bags (files, ROS 2 bag
  directories, or directories of bags), on ``--workers`` processes, and writes a DemoSet with
  beliefs recomputed by a point-mass filter. A bag whose clock jumps forward (a paused recording)
  gives one demonstration per part, or its first part, or an error (``--on-gap``). A bad bag is
  reported with its name and the others are still imported; the exit code is 0 when every bag was
  imported, 1 when some failed (the others are written unless ``--strict``), 2 when none could be.
"""
from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
from pathlib import Path

import numpy as np

from pbdpomdp.cli import _checks, one_line
from pbdpomdp.world import SOCKET_KINDS

NPZ_NAME = "teachers.npz"


def register(subparsers: argparse._SubParsersAction) -> None:
    teachers = subparsers.add_parser("teachers", help="simulate the teachers' protocol (300 trials) and write it")
    teachers.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    teachers.add_argument("--format", choices=("ros1", "ros2", "npz"), default="npz",
                          help="one bag per trial (ros1/ros2, plus index.json) or one DemoSet .npz (default)")
    teachers.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="ROS 2 storage plugin")
    teachers.add_argument("--compress", choices=("lz4", "bz2"), default=None, help="ROS 1 chunk compression")
    teachers.add_argument("--seed", type=int, default=0, help="protocol seed (default 0)")
    teachers.add_argument("--trials", type=int, default=None, metavar="N",
                          help="trials per teacher and socket (default: the protocol's 15)")
    teachers.add_argument("--jobs", "--workers", type=int, default=None, metavar="N",
                          help="worker processes for the simulation and the bag writing (1 to 4 x the cores, "
                               "-1: all cores; default: the protocol's, and 1 for the bags)")
    teachers.add_argument("--overwrite", action="store_true", help="replace existing files in DIR")
    teachers.set_defaults(func=run_teachers)

    imp = subparsers.add_parser("import", help="import ROS bags into a DemoSet with beliefs")
    imp.add_argument("paths", nargs="+", type=Path, metavar="BAG_OR_DIR", help="bags or directories of bags")
    imp.add_argument("--out", type=Path, required=True, metavar="FILE.npz", help="DemoSet file to write")
    imp.add_argument("--wrench-topic", default=None, metavar="T", help="WrenchStamped/Wrench topic")
    imp.add_argument("--pose-topic", default=None, metavar="T", help="PoseStamped/TransformStamped topic")
    imp.add_argument("--twist-topic", default=None, metavar="T", help="TwistStamped topic (else poses are differentiated)")
    imp.add_argument("--meta-topic", default=None, metavar="T", help="std_msgs/String JSON metadata topic")
    imp.add_argument("--socket", choices=SOCKET_KINDS, default=None,
                     help="socket of every bag (default: each bag's metadata, else A)")
    imp.add_argument("--transform", type=Path, default=None, metavar="FILE",
                     help="motion-capture -> wall frame: .npy 4x4, or .json with a 4x4 'matrix' or 'rotation'+'translation'")
    imp.add_argument("--no-bias", action="store_true", help="do not remove the force sensor's bias")
    imp.add_argument("--bias-window", type=float, default=None, metavar="S", help="seconds searched for still samples (0.2)")
    imp.add_argument("--rotate-wrench", action="store_true", help="the wrench is in the sensor frame: rotate it by the pose")
    imp.add_argument("--differentiate", action="store_true", help="ignore twists, differentiate the poses")
    imp.add_argument("--truncate", action="store_true", help="cut a trial to its motion stream if that stops early")
    imp.add_argument("--on-gap", choices=("split", "cut", "error"), default="split",
                     help="at a gap in time (a paused recording, a clock jump forward > 10 periods and 0.5 s): "
                          "split the trial there (default), keep its first part, or refuse the bag")
    imp.add_argument("--no-beliefs", action="store_true", help="do not compute beliefs")
    imp.add_argument("--active-threshold", type=float, default=None, metavar="TAU",
                     help="PMF active-region threshold (default 1e-13, ~6x faster, same beliefs; 0: whole grid)")
    imp.add_argument("--strict", action="store_true", help="write nothing if any bag fails")
    imp.add_argument("--workers", type=int, default=1, metavar="N",
                     help="worker processes reading the bags (1 to 4 x the cores, -1: all cores; default 1)")
    imp.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    imp.set_defaults(func=run_import)


def _bar(total: int | None, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="trial", file=sys.stderr, leave=False, disable=None)


# -- teachers -----------------------------------------------------------------------------------
def _run_protocol(seed: int, trials: int | None, jobs: int | None, total: int) -> "DemoSet":  # noqa: F821
    try:
        from pbdpomdp.protocol import run_protocol
    except ImportError as error:
        raise ValueError(f"the simulated teachers are not available ({error})") from None

    parameters = inspect.signature(run_protocol).parameters
    kwargs = {}
    if trials is not None:
        name = next((n for n in ("trials", "trials_per_socket", "n_trials") if n in parameters), None)
        if name is None:
            raise ValueError("--trials: this run_protocol takes no number of trials")
        kwargs[name] = trials
    if jobs is not None:
        if "n_jobs" not in parameters:
            raise ValueError("--jobs: this run_protocol takes no number of workers")
        kwargs["n_jobs"] = jobs
    if "progress" in parameters:
        with _bar(total, "teachers") as bar:
            return run_protocol(seed, progress=bar.update, **kwargs)
    print(f"simulating {total} trials ...", file=sys.stderr)
    return run_protocol(seed, **kwargs)


def _check_teachers_out(out: Path, fmt: str, overwrite: bool) -> None:
    """Before the simulation: ``out`` is a writable folder, and holds no earlier output unless ``overwrite``."""
    _checks.output_dir(out)
    if fmt == "npz":
        _checks.output_file(out / NPZ_NAME, overwrite)
        return
    from pbdpomdp.io.rosbag.export import INDEX_NAME

    found = sorted(p.name for p in out.glob("trial_*")) + ([INDEX_NAME] if (out / INDEX_NAME).exists() else [])
    if found and not overwrite:
        raise FileExistsError(f"--out {out} holds bags already ({', '.join(found[:3])}"
                              f"{', ...' if len(found) > 3 else ''}; pass --overwrite to replace them)")


def run_teachers(args: argparse.Namespace) -> int:
    from pbdpomdp.io.rosbag import export_bags

    if args.trials is not None and args.trials < 1:
        raise ValueError(f"--trials must be at least 1, got {args.trials}")
    args.jobs = _checks.workers(args.jobs, "--jobs")
    _check_teachers_out(args.out, args.format, args.overwrite)
    demos = _run_protocol(args.seed, args.trials, args.jobs, 10 * 2 * (15 if args.trials is None else args.trials))
    args.out.mkdir(parents=True, exist_ok=True)
    if args.format == "npz":
        target = args.out / NPZ_NAME
        demos.save(target)
        written = f"{target}"
    else:
        with _bar(len(demos), f"writing {args.format} bags") as bar:
            paths = export_bags(demos, args.out, format=args.format, storage=args.storage, compression=args.compress,
                                overwrite=args.overwrite, progress=bar.update, n_jobs=args.jobs or 1)
        written = f"{len(paths)} bags and index.json in {args.out}"
    success = sum(bool(d.meta.get("success", False)) for d in demos)
    print(f"{len(demos)} demonstrations ({success} successful, seed {args.seed}): {written}")
    return 0


# -- import -------------------------------------------------------------------------------------
def _load_transform(path: Path | None) -> np.ndarray | tuple | None:
    if path is None:
        return None
    if not path.is_file():
        raise FileNotFoundError(f"--transform file {path} does not exist")
    if path.suffix == ".npy":
        from pbdpomdp._npz import load_npy

        return load_npy(path, "--transform file (.npy)")
    try:
        data = json.loads(path.read_text())
    except ValueError as error:
        raise ValueError(f"--transform file {path} is not JSON: {error}") from None
    if isinstance(data, dict) and "matrix" in data:
        return np.asarray(data["matrix"], dtype=float)
    if isinstance(data, dict) and {"rotation", "translation"} <= set(data):
        return (np.asarray(data["rotation"], dtype=float), np.asarray(data["translation"], dtype=float))
    if isinstance(data, list):
        return np.asarray(data, dtype=float)
    raise ValueError(f"--transform file {path} must hold a 4x4 list, {{'matrix': 4x4}} or {{'rotation', 'translation'}}")


def _options(args: argparse.Namespace):
    from pbdpomdp.io.rosbag import ImportOptions

    fields = {
        "pose_topic": args.pose_topic,
        "twist_topic": args.twist_topic,
        "transform": _load_transform(args.transform),
        "rotate_wrench": args.rotate_wrench,
        "differentiate": args.differentiate,
        "truncate": args.truncate,
        "on_gap": args.on_gap,
    }
    if args.wrench_topic is not None:
        fields["wrench_topic"] = args.wrench_topic
    if args.meta_topic is not None:
        fields["meta_topic"] = args.meta_topic
    if args.no_bias:
        fields["remove_bias"] = False
    if args.bias_window is not None:
        fields["bias_window"] = args.bias_window
    if args.socket is not None:
        fields["meta"] = {"socket": args.socket}
    return ImportOptions(**fields)


def run_import(args: argparse.Namespace) -> int:
    from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
    from pbdpomdp.io.dataset import DEFAULT_PRIOR, DemoSet
    from pbdpomdp.io.rosbag import find_bags, import_bags
    from pbdpomdp.world import World

    if args.out.suffix != ".npz":
        raise ValueError(f"--out must be a .npz file, got {args.out}")
    args.workers = _checks.workers(args.workers)
    _checks.output_file(args.out, args.overwrite)
    if not args.out.parent.is_dir():
        raise FileNotFoundError(f"--out directory {args.out.parent} does not exist")
    tau = args.active_threshold
    if tau is not None and not (math.isfinite(tau) and 0.0 <= tau < 1.0):  # as the filter wants, but before the import
        raise ValueError(f"--active-threshold must be in [0, 1), got {tau}")
    options = _options(args)
    bags, errors = find_bags(args.paths)
    with _bar(len(bags), "importing") as bar:
        result = import_bags(bags, options, progress=bar.update, n_jobs=args.workers)
    errors += list(result.errors)
    demos = list(result.demos)
    tau = ACTIVE_THRESHOLD if args.active_threshold is None else args.active_threshold
    if not args.no_beliefs and demos:
        filters: dict[str, PointMassFilter] = {}
        with _bar(len(demos), "beliefs") as bar:
            for i, demo in enumerate(demos):
                if "socket" not in demo.meta:
                    print(f"pbdpomdp import: {demo.meta['import']['file']}: no socket in its metadata; beliefs "
                          "computed for socket A (pass --socket to choose)", file=sys.stderr)
                socket = str(demo.meta.get("socket", "A"))
                if socket not in SOCKET_KINDS:
                    errors.append((Path(demo.meta["import"]["file"]), ValueError(f"unknown socket {socket!r} in its metadata")))
                    demos[i] = None
                    continue
                if socket not in filters:
                    filters[socket] = PointMassFilter(World.default(socket), Grid.standard(), active_threshold=tau)
                demos[i] = demo.with_beliefs(filters[socket], rng=np.random.default_rng(i))
                bar.update(1)
        demos = [d for d in demos if d is not None]
    for path, error in errors:
        message = one_line(error)
        print(f"pbdpomdp import: {message if str(path) in message else f'{path}: {message}'}", file=sys.stderr)
    if not demos:
        print("pbdpomdp import: no bag could be imported; nothing written", file=sys.stderr)
        return 2
    if errors and args.strict:
        print(f"pbdpomdp import: {len(errors)} bag(s) failed and --strict is set; nothing written", file=sys.stderr)
        return 1
    meta = {"sources": [str(p) for p in args.paths], "options": {
        k: v for k, v in vars(args).items() if k not in ("func", "paths", "out", "transform", "workers", "overwrite") and not callable(v)}}
    if not args.no_beliefs:
        meta["beliefs"] = {"filter": "PointMassFilter", "grid": Grid.standard().to_json(), "active_threshold": tau,
                           "prior": DEFAULT_PRIOR.to_json(), "sockets": "each demonstration's meta['socket'] (A if absent)"}
    DemoSet(demos, meta).save(args.out)
    beliefs = "without" if args.no_beliefs else "with"
    print(f"{len(demos)} demonstrations {beliefs} beliefs written to {args.out}"
          + (f"; {len(errors)} bag(s) failed (listed above)" if errors else ""))
    return 1 if errors else 0
