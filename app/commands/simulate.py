"""``implied simulate``: a simulated Study A cohort replayed with every implication model (5.1).

The robot learns online from the simulated participants' own labels (the Human-Implication
condition), then the cohort is replayed with each method; a Table-1-like table is printed and the
JSON written is ``{"domain", "participants", "eval_step", "methods": {name: {"f1": {"mean", "se"},
"l2": {...}, "conflict": {...}, "f1_curve": [...]}}}``. Same arguments, same bytes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.evaluation.methods import NAMES

HELP = "simulate a Study A cohort and replay it with each implication model (Table 1 with F1)"

DOMAIN_CHOICES = ("sandwich", "block_sorting")
DEFAULT_METHODS = "human,implied,fixed,no_prior,implied_knn"


def _positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _jobs(text: str) -> int:
    """argparse type: joblib's n_jobs, a positive count or -1 for every core."""
    value = int(text) if text.lstrip("-").isdigit() else 0
    if value == 0 or value < -1:
        raise argparse.ArgumentTypeError(f"expected a count >= 1 or -1, got {text!r}")
    return value


def _threshold(text: str) -> float | str:
    """argparse type: a number, or 'none' for no absolute bar."""
    if text.lower() == "none":
        return "none"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'none', got {text!r}") from None


def method_list(text: str) -> list[str]:
    """argparse type: comma-separated implication names, each known, none repeated."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in names if m not in NAMES]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown method(s) {unknown or [text]}; valid: {', '.join(NAMES)}"
        )
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"method listed twice in {text!r}")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The issue's flags, plus --condition, --n-jobs and the human-model knobs."""
    parser.add_argument("--domain", required=True, choices=DOMAIN_CHOICES)
    parser.add_argument("--participants", type=_positive, default=18)
    parser.add_argument("--episodes", type=_positive, default=3, help="episodes per participant")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", type=method_list, default=method_list(DEFAULT_METHODS),
                        help=f"comma-separated, from: {', '.join(NAMES)}")
    parser.add_argument("--out", type=Path, help="write the JSON results here")
    parser.add_argument("--condition", choices=("human", "fixed"), default="human",
                        help="implication the robot learns with online (Study A condition)")
    parser.add_argument("--criterion", choices=("step", "loglik", "grad"), default="step",
                        help="PIE convergence criterion (learner default: step length)")
    parser.add_argument("--gp-variance", choices=("latent", "bernoulli"), default="latent",
                        help="v of IMPLIED's λ = 1 − 4v: Var[σ(f)] (spec-notes) or μ(1 − μ)")
    parser.add_argument("--gp-scope", choices=("pooled", "collaborator"), default="pooled",
                        help="IMPLIED's GP: one on all direct evidence, or one per collaborator")
    parser.add_argument("--n-jobs", type=_jobs, default=1,
                        help="joblib workers over participants (-1 = every core)")
    for name in ("beta", "noise", "tolerance"):
        parser.add_argument(f"--human-{name}", type=float,
                            help=f"simulated human's {name} (default: simulate.HUMAN_DEFAULTS)")
    parser.add_argument("--human-threshold", type=_threshold,
                        help="simulated human's absolute acceptance bar ('none' = off, default)")


def _cell(stat: dict[str, Any]) -> str:
    """'0.71 ± 0.06' (or 'n/a')."""
    if stat["mean"] is None:
        return "n/a"
    return f"{stat['mean']:.2f} ± {stat['se'] or 0.0:.2f}"


def table(result: dict[str, Any]) -> str:
    """The results laid out like the paper's Table 1 (one domain), with F1 added."""
    head = f"{'Implication':<13}{'F1 ↑':>14}{'L2 Error ↓':>16}{'Conflict Prop. ↓':>20}"
    lines = [
        f"{result['domain']}: {result['participants']} participants, "
        f"evaluated at step {result['eval_step']} (earliest task completion)",
        head,
        "-" * len(head),
    ]
    for name, stats in result["methods"].items():
        lines.append(f"{NAMES[name]:<13}{_cell(stats['f1']):>14}{_cell(stats['l2']):>16}"
                     f"{_cell(stats['conflict']):>20}")
    return "\n".join(lines)


def _schema(result: dict[str, Any], cohort: Any) -> dict[str, Any]:
    """The issue's JSON schema, plus what produced it (seed, episodes, human model, learner)."""
    keep = ("f1", "l2", "conflict", "f1_curve")
    methods = {m: {k: v[k] for k in keep} for m, v in result["methods"].items()}
    provenance = {"seed": cohort.seed, "episodes": len(cohort.participants[0].episodes),
                  "human_model": cohort.human_model, "learner": cohort.config}
    return {**{k: result[k] for k in ("domain", "participants", "eval_step")}, "methods": methods,
            **provenance}


def llm_client(methods: Sequence[str]) -> Any:
    """The LLMClient from settings when an LLM method is asked for (None otherwise)."""
    if not any(m.startswith("llm") for m in methods):
        return None
    from app.config import Settings
    from app.learning.llm import LLMClient

    settings = Settings()
    if not settings.llm_base_url:
        raise ValueError("LLM methods need IMPLIED_LLM_BASE_URL (and _MODEL, _API_KEY) set")
    return LLMClient(settings.llm_base_url, settings.llm_model, settings.llm_api_key or "",
                     settings.llm_timeout)


def _inconsistency(domain: Any, cohort: Any) -> str:
    """Timestep and label inconsistency of the simulated labels vs the fixed rule (sec. 3)."""
    from app.learning import metrics
    from app.learning.simulate import participant_history

    hists = [participant_history(domain, p) for p in cohort.participants]
    ts = metrics.mean_se([metrics.timestep_inconsistency(h) for h in hists])
    ls = metrics.mean_se([metrics.label_inconsistency(h) for h in hists])
    return (f"simulated labels vs fixed rule: timestep inconsistency {ts[0]:.2f} ± {ts[1]:.2f}, "
            f"label inconsistency {ls[0]:.2f} ± {ls[1]:.2f}")


def run(args: argparse.Namespace) -> int:
    """Simulate, replay, print the table, write the JSON; 2 on arguments the domain rejects."""
    from app.domains import get_domain
    from app.learning.learner import LearnerConfig
    from app.learning.replay import replay
    from app.learning.simulate import simulate_cohort

    domain = get_domain(args.domain)
    if args.episodes > len(domain.initial_state_ids):
        print(f"implied simulate: error: --episodes {args.episodes} exceeds the "
              f"{len(domain.initial_state_ids)} initial states of {args.domain}", file=sys.stderr)
        return 2
    human_model = {k: getattr(args, f"human_{k}") for k in ("beta", "noise", "tolerance",
                                                              "threshold")}
    human_model = {k: v for k, v in human_model.items() if v is not None}
    if human_model.get("threshold") == "none":
        human_model["threshold"] = None
    try:
        llm = llm_client(args.methods)
        config = LearnerConfig(implication=args.condition, criterion=args.criterion,
                               gp_variance=args.gp_variance, gp_scope=args.gp_scope)
        cohort = simulate_cohort(domain, args.participants, args.episodes, args.seed, config,
                                 human_model)
    except ValueError as exc:
        print(f"implied simulate: error: {exc}", file=sys.stderr)
        return 2
    result = _schema(replay(cohort, args.methods, seed=args.seed, n_jobs=args.n_jobs, llm=llm),
                     cohort)
    print(_inconsistency(domain, cohort))
    print(table(result))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0
