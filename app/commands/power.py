"""``implied power``: the probability that a planned study detects a difference between two methods.

Simulates S cohorts per planned size with the calibrated simulated human, fits the paper's linear
mixed-effects model to each (`app.evaluation.power`), and prints and writes the power with a
binomial CI: ``power.json`` (design, power per size, every trial's p-value) and ``power.svg``.
Same arguments, same bytes, locally or on a Dask cluster.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app.commands.simulate import (
    _positive,
    add_human_arguments,
    add_parallel_arguments,
    domain_arg,
    human_overrides,
    method_list,
    too_many_episodes,
)

HELP = "power analysis: how often a planned study would detect a difference between two methods"


def _sizes(text: str) -> list[int]:
    """argparse type: comma-separated participant counts, each >= 2, increasing."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 6,12,18, got {text!r}") from None
    if not sizes or min(sizes) < 2 or sorted(set(sizes)) != sizes:
        raise argparse.ArgumentTypeError(
            f"sizes must be increasing integers >= 2 (participants per condition), got {text!r}")
    return sizes


def _two_methods(text: str) -> list[str]:
    """argparse type: exactly two implication names, the reference first (may repeat: null)."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    if len(names) != 2:
        raise argparse.ArgumentTypeError(f"expected two methods like fixed,implied, got {text!r}")
    for name in names:
        method_list(name)  # raises for an unknown name
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The design (domain, sizes, episodes, between/within, two methods, metric) and S."""
    from app.evaluation.power import DESIGNS, REPLAY_METRICS

    parser.add_argument("--domain", required=True, type=domain_arg,
                        help="an installed domain id (`implied domains`)")
    parser.add_argument("--sizes", type=_sizes, default=_sizes("6,12,18"),
                        help="participants per condition to plan for (within: in all)")
    parser.add_argument("--episodes", type=_positive, default=3, help="episodes per participant")
    parser.add_argument("--design", choices=DESIGNS, default="within",
                        help="within: every participant's data replayed under both methods "
                             "(sec. 5.1); between: one group per method, learning online")
    parser.add_argument("--methods", type=_two_methods, default=_two_methods("fixed,implied"),
                        help="reference,other (a between design may name one twice: a null "
                             "check whose power is the false-positive rate)")
    parser.add_argument("--metric", choices=REPLAY_METRICS, default="l2",
                        help="between designs: l2 or conflict of the online robot")
    parser.add_argument("--cohorts", type=_positive, default=100, help="S cohorts per size")
    parser.add_argument("--alpha", type=float, default=0.05)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--condition", default="mixed",
                        help="within: online condition the data were collected under "
                             "(default Study A's mixed)")
    parser.add_argument("--max-steps", type=_positive, default=150,
                        help="cut an episode after this many joint steps")
    parser.add_argument("--gp-variance", choices=("bernoulli", "latent"), default="bernoulli")
    parser.add_argument("--out", type=Path, default=Path("power"),
                        help="directory for power.json and power.svg")
    add_parallel_arguments(parser)
    add_human_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Simulate, fit, print the table, write power.json and power.svg; 2 on a bad design."""
    from app.domains import get_domain
    from app.evaluation import power
    from app.evaluation.parallel import cluster, run_jobs, scheduler_address
    from app.learning.learner import LearnerConfig
    from app.learning.simulate import complete_human_model, condition_of

    if too_many_episodes("power", get_domain(args.domain), args.episodes):
        return 2
    try:
        condition_of(0, 2, args.condition)
        design = power.Design(
            args.domain, tuple(args.sizes), tuple(args.methods), args.metric, args.design,
            args.episodes, args.cohorts, args.seed, args.alpha, args.condition,
            complete_human_model(args.domain, human_overrides(args)),
            LearnerConfig(gp_variance=args.gp_variance), args.max_steps)
        with cluster(scheduler_address(args.dask_scheduler)):
            trials = run_jobs(power.jobs(design), args.n_jobs, "cohorts", not args.quiet)
    except ValueError as exc:
        print(f"implied power: error: {exc}", file=sys.stderr)
        return 2
    result = power.summarise(design, trials)
    print(power.table(result))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "power.json").write_text(json.dumps(result, indent=1) + "\n")
    power.plot(result, args.out / "power.svg")
    print(f"wrote {args.out / 'power.json'} and {args.out / 'power.svg'}")
    return 0
