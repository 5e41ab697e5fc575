"""`pbdpomdp learn DATA.npz --policy gmm|qem [--teacher ID ...] --out POLICY.npz`: learn a search policy."""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "learn", help="learn a GMM or Q-EM search policy from a DemoSet with beliefs",
        description="Learn the belief policy pi_theta1 (GMM: standard EM; qem: fitted policy evaluation "
                    "+ TD-error weighted EM) from demonstrations, and optionally the wrench policy pi_theta2.",
    )
    parser.add_argument("data", type=Path, metavar="DATA.npz", help="DemoSet file (with beliefs)")
    parser.add_argument("--policy", choices=("gmm", "qem"), required=True, help="learning method")
    parser.add_argument("--out", type=Path, required=True, metavar="POLICY.npz", help="policy file to write")
    parser.add_argument("--teacher", type=int, action="append", default=None, metavar="ID",
                        help="learn from this teacher's demonstrations only (repeatable)")
    parser.add_argument("--components", type=int, default=None, metavar="K",
                        help="number of Gaussians (default: chosen by BIC)")
    parser.add_argument("--rounds", type=int, default=1, metavar="N",
                        help="rounds of evaluation and improvement for qem (default 1, as in the thesis)")
    parser.add_argument("--subsample", type=int, default=1, metavar="N", help="keep every N-th policy sample")
    parser.add_argument("--critic-stride", type=int, default=1, metavar="N",
                        help="samples per critic transition (default 1; gamma 0.99 per 100 Hz step is a ~1 s horizon)")
    parser.add_argument("--weight-clip", type=float, default=0.0, metavar="Q",
                        help="rescale the TD errors between their Q and 1-Q quantiles (default 0: min-max)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the EM initialisation (default 0)")
    parser.add_argument("--wrench-out", type=Path, default=None, metavar="FILE.npz",
                        help="also learn the wrench policy pi_theta2 and write it here")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pbdpomdp.cli import _checks
    from pbdpomdp.io.dataset import DemoSet
    from pbdpomdp.policy.learn import LearnConfig, learn_policy, learn_wrench_policy

    _checks.output_file(args.out, args.overwrite)
    _checks.output_file(args.wrench_out, args.overwrite, "--wrench-out")
    if args.wrench_out is not None and args.wrench_out.absolute() == args.out.absolute():
        raise ValueError(f"--wrench-out and --out are the same file {args.out}")
    config = dataclasses.replace(LearnConfig(), n_components=args.components, rounds=args.rounds,
                                 subsample=args.subsample, critic_stride=args.critic_stride,
                                 weight_clip_quantile=args.weight_clip)
    demos = DemoSet.load(args.data)
    result = learn_policy(demos, args.policy, rng=args.seed, config=config, teachers=args.teacher)
    meta = result.policy.metadata
    meta["data"] = str(args.data)
    meta["seed"] = args.seed
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result.policy.save(args.out)
    line = (f"pbdpomdp learn: {args.policy} policy, K={meta['n_components']}, {meta['n_samples']} samples "
            f"from {meta['n_demonstrations']} demonstrations (teachers {meta['teachers'] or 'unknown'})")
    if result.critic is not None:
        line += (f"; critic: {result.critic.n_sweeps_} sweeps, residual {result.critic.residuals_[-1]:.3g}"
                 f"{'' if result.critic.converged_ else ' (not converged)'}")
    print(line)
    print(f"pbdpomdp learn: wrote {args.out}")
    if args.wrench_out is not None:
        wrench = learn_wrench_policy(demos, rng=args.seed, config=config, teachers=args.teacher)
        wrench.metadata["data"] = str(args.data)
        args.wrench_out.parent.mkdir(parents=True, exist_ok=True)
        wrench.save(args.wrench_out)
        print(f"pbdpomdp learn: wrench policy, K={wrench.model.n_components_}, "
              f"{wrench.metadata['n_samples']} contact samples; wrote {args.wrench_out}")
    return 0
