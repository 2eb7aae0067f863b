"""``implied check-study FILE``: validate a study file and estimate how long a session takes.

Validates the file as the server would (fields, domains, initial states, learner values), then
prints the estimated session length from simulated participants (`app.study.duration`): minutes
with a range, steps and judgments a session, minutes per page kind, and a warning when the
consent text's stated minutes differ from the estimate by more than 25 %. ``--episodes`` and
``--max-steps`` estimate a shortened variant (docs/participant_flow.md "Session length").
Exit 0 when the file is valid (1 with ``--strict`` and a warning), 1 when it is not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import ValidationError

from app.study import duration

HELP = "validate a study file and estimate the length of a session (warns on the consent's minutes)"


def _count(text: str) -> int:
    """argparse type: an integer >= 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return int(text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE, --rollouts, --seed, --episodes, --max-steps, --json, --strict."""
    parser.add_argument("file", type=Path, help="the study's TOML file")
    parser.add_argument("--rollouts", type=_count, default=6,
                        help="simulated participants per task (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated participants")
    parser.add_argument("--episodes", type=_count, help="what if every task had N episodes")
    parser.add_argument("--max-steps", type=_count, help="what if the step cap were N")
    parser.add_argument("--json", action="store_true", help="print the estimate as JSON")
    parser.add_argument("--strict", action="store_true", help="exit 1 when there is a warning")


def run(args: argparse.Namespace) -> int:
    """Validate, estimate, print; see the module docstring for the exit codes."""
    # deferred: loads scipy
    from app.study.config import check_study, load_study_file

    try:
        cfg, _, _ = load_study_file(args.file)
        check_study(cfg)
    except (OSError, ValidationError, ValueError) as exc:
        print(f"{args.file}: not a usable study file: {exc}", file=sys.stderr)
        return 1
    what_if = args.episodes is not None or args.max_steps is not None
    if what_if:
        cfg = duration.with_options(cfg, args.episodes, args.max_steps)
    est = duration.estimate(cfg, rollouts=args.rollouts, seed=args.seed)
    warnings = [] if what_if else duration.check(cfg, est)
    if args.json:
        print(json.dumps({"study": cfg.id, "estimate": est.to_dict(),
                          "consent_minutes": duration.consent_minutes(cfg.consent_text),
                          "warnings": warnings}, indent=2))
    else:
        print("\n".join(report(cfg, est, what_if)))
        for warning in warnings:
            print(f"warning: {warning}")
    return 1 if warnings and args.strict else 0


def report(cfg, est, what_if: bool) -> list[str]:
    """The estimate in plain lines."""
    tasks = ", ".join(f"{t.domain} × {t.episodes}" for t in cfg.tasks)
    rates = duration.Rates()
    lines = [
        f"{cfg.id}: {cfg.title}" + ("  (what-if variant)" if what_if else ""),
        f"  {cfg.design} subjects; tasks (episodes): {tasks}; step cap {cfg.max_steps}"
        + ("; practice" if cfg.practice else ""),
        f"  estimated session: {est.minutes:.0f} minutes ("
        + (f"{est.low:.0f}–{est.high:.0f} at {rates.judgment_low:g}–{rates.judgment_high:g} s a "
           "judgment; " if est.judgments else "")
        + f"{est.rollouts} simulated participants a task)",
        f"  a session: {est.steps:.0f} steps, {est.judgments:.0f} acceptable / not-acceptable "
        "answers" + ("; labels a step: " + ", ".join(
            f"{d} {n:.1f}" for d, n in est.labels_per_step.items()) if cfg.label_unchosen
            else ""),
        "  minutes per page kind: " + ", ".join(
            f"{k} {v:.1f}" for k, v in sorted(est.parts.items(), key=lambda kv: -kv[1])),
    ]
    if not what_if:
        stated = duration.consent_minutes(cfg.consent_text)
        lines.append(f"  the consent text states: {f'{stated:g} minutes' if stated else 'nothing'}")
    return lines
