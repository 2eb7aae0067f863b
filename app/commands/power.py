"""``implied power``: the probability that a planned study detects a difference between two methods.

Simulates S cohorts per planned size with the calibrated simulated human, fits the report's
model to each (`app.evaluation.power`), and prints and writes the power with a binomial CI, the
contrast's SD next to the model's SE, the standardised effect and the smallest N reaching the
target power: ``power.json`` (design, power per size, every trial) and ``power.svg``.
``--calibrate`` runs the null check (the reference method in both arms) and says whether the
rejection rate's CI contains α. Same arguments, same bytes, locally or on a Dask cluster.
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
    judge_record,
    method_list,
    too_many_episodes,
    uncalibrated,
    warn_preset,
)
from app.domains import get_domain
from app.evaluation import power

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


def _domains(text: str) -> str:
    """argparse type: one or more installed domain ids, comma-separated (the design's tasks)."""
    names = [d.strip() for d in text.split(",") if d.strip()]
    if not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError("expected installed domain ids, comma-separated and "
                                         f"each once (`implied domains`), got {text!r}")
    return ",".join(domain_arg(n) for n in names)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The design (domain, sizes, episodes, between/within, two methods, metric) and S."""
    # deferred: loads scipy
    from app.evaluation.power import DESIGNS, PREFERENCES, REPLAY_METRICS

    parser.formatter_class = argparse.ArgumentDefaultsHelpFormatter  # --help shows defaults
    parser.add_argument("--domain", required=True, type=_domains,
                        help="installed domain id(s) (`implied domains`); a between design may "
                             "list several, comma-separated: every participant plays each task "
                             "and the report's two-task model applies (one task: OLS)")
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
    parser.add_argument("--preferences", choices=PREFERENCES, default="random",
                        help="between: each participant picks a preference option at random "
                             "(as real participants choose), or options cycle within each arm "
                             "(balanced; the model then adds the option per task)")
    parser.add_argument("--cohorts", type=_positive, default=100, help="S cohorts per size")
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level")
    parser.add_argument("--target", type=float, default=0.8,
                        help="power to plan for: the output names the smallest N reaching it")
    parser.add_argument("--calibrate", action="store_true",
                        help="null check: the reference method (first of --methods) in both "
                             "arms of a between design; reports the rejection rate and its CI")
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
    add_human_arguments(parser, both=True)


def run(args: argparse.Namespace) -> int:
    """Simulate, fit, print the table, write power.json and power.svg; 2 on a bad design."""
    # deferred: loads joblib, scipy
    from app.evaluation.parallel import cluster, run_jobs, scheduler_address
    from app.learning.learner import LearnerConfig
    from app.learning.simulate import complete_human_model, condition_of

    if any(too_many_episodes("power", get_domain(d), args.episodes)
           for d in args.domain.split(",")):
        return 2
    if args.calibrate and args.design != "between":
        print("implied power: error: --calibrate needs --design between (a within design "
              "replays one method identically, so it has no null to check)", file=sys.stderr)
        return 2
    methods = (args.methods[0], args.methods[0]) if args.calibrate else tuple(args.methods)
    domains = args.domain.split(",")
    kinds = ("random_utility", "mixture") if args.human_model == "both" else (args.human_model,)
    results = {}
    for kind in kinds:
        given = human_overrides(args, kind)
        warn_preset("power", domains, given)
        try:
            given = uncalibrated("power", domains, given)
            condition_of(0, 2, args.condition)
            design = power.Design(
                args.domain, tuple(args.sizes), methods, args.metric, args.design,
                args.episodes, args.cohorts, args.seed, args.alpha, args.condition,
                complete_human_model(domains[0], given) if len(domains) == 1
                else given,  # several tasks: each completed with its own preset
                LearnerConfig(gp_variance=args.gp_variance), args.max_steps,
                preferences=args.preferences, target=args.target)
            with cluster(scheduler_address(args.dask_scheduler)):
                trials = run_jobs(power.jobs(design), args.n_jobs, "cohorts", not args.quiet)
        except ValueError as exc:
            print(f"implied power: error: {exc}", file=sys.stderr)
            return 2
        results[kind] = {**power.summarise(design, trials), "judge": judge_record(domains, given)}
    args.out.mkdir(parents=True, exist_ok=True)
    for kind, result in results.items():
        record = result["judge"]
        versions = ", ".join(f"{d} {v or 'unversioned'}"
                             for d, v in record["preset_version"].items())
        print(f"simulated participant: {kind} judge (preset {versions})")
        print(power.table(result))
        power.plot(result, args.out / (f"power_{kind}.svg" if len(kinds) > 1 else "power.svg"))
    if len(kinds) > 1:
        print(sensitivity(results))
        out = {"judges": results, "smallest_n": {k: r["smallest_n"] for k, r in results.items()}}
    else:
        out = results[kinds[0]]
    (args.out / "power.json").write_text(json.dumps(out, indent=1) + "\n")
    svgs = ", ".join(str(args.out / (f"power_{k}.svg" if len(kinds) > 1 else "power.svg"))
                     for k in kinds)
    print(f"wrote {args.out / 'power.json'} and {svgs}")
    return 0


def sensitivity(results: dict[str, dict]) -> str:
    """The smallest N reaching the target power under each judge, side by side."""
    lines = ["how the plan depends on the simulated judge (smallest N reaching the target):"]
    tasks = dict.fromkeys(t for r in results.values() for t in r["smallest_n"])
    for task in tasks:
        cells = [f"{kind} {r['smallest_n'].get(task) or 'not reached'}"
                 for kind, r in results.items()]
        lines.append(f"  {task}: " + ", ".join(cells))
    return "\n".join(lines)
