"""``implied simulate``: a simulated Study A cohort replayed with every implication model (5.1).

The robot learns online from the simulated participants' own labels (the Human-Implication
condition), then the cohort is replayed with each method; a Table-1-like table is printed and the
JSON written is ``{"domain", "participants", "eval_step", "methods": {name: {"f1": {"mean", "se"},
"f1_macro", "f1_weighted", "accuracy", "l2": {...}, "conflict": {...}, "f1_curve": [...],
"f1_macro_curve", "f1_weighted_curve", "accuracy_curve"}}}``. Same arguments, same bytes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.config import Settings
from app.domains import DomainError, get_domain, get_plugin
from app.evaluation.methods import NAMES

HELP = "simulate a Study A cohort and replay it with each implication model (Table 1 with F1)"



def domain_arg(name: str) -> str:
    """`--domain`: an installed domain id (`implied domains`), else a usage error."""
    try:
        get_plugin(name)
    except DomainError as error:
        raise argparse.ArgumentTypeError(str(error).splitlines()[0]) from None
    return name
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
    parser.add_argument("--domain", required=True, type=domain_arg,
                        help="an installed domain id (`implied domains`)")
    parser.add_argument("--participants", type=_positive, default=18)
    parser.add_argument("--episodes", type=_positive, default=3, help="episodes per participant")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=_positive, default=150,
                        help="cut an episode after this many joint steps (not completed)")
    parser.add_argument("--methods", type=method_list, default=method_list(DEFAULT_METHODS),
                        help=f"comma-separated, from: {', '.join(NAMES)}")
    parser.add_argument("--out", type=Path, help="write the JSON results here")
    parser.add_argument("--condition", choices=("mixed", "human", "fixed"), default="mixed",
                        help="implication the robot learns with online: Study A's half "
                             "Fixed-Rule, half Human (mixed), or everyone in one condition")
    parser.add_argument("--criterion", choices=("step", "loglik", "grad"), default="step",
                        help="PIE convergence criterion (learner default: step length)")
    parser.add_argument("--gp-variance", choices=("bernoulli", "latent"), default="bernoulli",
                        help="v of IMPLIED's λ = 1 − 4v: μ(1 − μ) (appendix) or Var[σ(f)]")
    parser.add_argument("--gp-scope", choices=("pooled", "collaborator"), default="pooled",
                        help="IMPLIED's GP: one on all direct evidence, or one per collaborator")
    add_parallel_arguments(parser)
    add_human_arguments(parser)


def add_parallel_arguments(parser: argparse.ArgumentParser) -> None:
    """--n-jobs, --dask-scheduler, --quiet (shared by simulate and power)."""
    parser.add_argument("--n-jobs", type=_jobs, default=1,
                        help="joblib workers over independent units (-1 = every core)")
    parser.add_argument("--dask-scheduler", metavar="tcp://HOST:PORT",
                        help="run the units on this Dask distributed scheduler (default: "
                             "$IMPLIED_DASK_SCHEDULER; needs the [cluster] extra)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


# --human-* flags of each participant model (humans.HUMAN_PRESETS / BOLTZMANN_DEFAULTS)
RANDOM_UTILITY_FLAGS = ("judge_noise", "own_margin", "perception_noise", "button_margin",
                        "alt_margin", "lapse", "rho_a", "rho_b")  # rho_*: the mixture judge's
BOLTZMANN_FLAGS = ("noise", "tolerance", "threshold")


def add_human_arguments(parser: argparse.ArgumentParser, both: bool = False) -> None:
    """--human-model and its parameters (unset: the domain's preset); `both`: also "both"."""
    # deferred: loads scipy
    from app.learning.humans import DEFAULT_HUMAN_MODEL, HUMAN_MODELS

    parser.add_argument("--human-model", choices=(*HUMAN_MODELS, *(("both",) if both else ())),
                        default=DEFAULT_HUMAN_MODEL,
                        help="simulated participant: shared random utility (calibrated preset "
                             "per domain), the step-level mixture of fixed-rule and "
                             "random-utility labelling (issue 25), or the former Boltzmann "
                             "actor with a separate judge"
                             + ("; both: random_utility and mixture, side by side" if both
                                else ""))
    parser.add_argument("--human-beta", type=float, help="β of the human's own action choice")
    for name in RANDOM_UTILITY_FLAGS + BOLTZMANN_FLAGS[:2]:
        parser.add_argument(f"--human-{name.replace('_', '-')}", type=float,
                            help=f"simulated human's {name} (default: the model's preset)")
    parser.add_argument("--human-threshold", type=_threshold,
                        help="Boltzmann human's absolute acceptance bar ('none' = off, default)")


def human_overrides(args: argparse.Namespace, kind: str | None = None) -> dict[str, Any]:
    """{"model": ..., parameter: value} for every --human-* flag given (`kind` names the judge
    when --human-model both)."""
    names = ("beta", *RANDOM_UTILITY_FLAGS, *BOLTZMANN_FLAGS)
    given = {k: getattr(args, f"human_{k}") for k in names}
    given = {k: v for k, v in given.items() if v is not None}
    if given.get("threshold") == "none":
        given["threshold"] = None
    return {"model": kind or args.human_model, **given}


def uncalibrated(command: str, domains: Sequence[str], given: dict[str, Any]) -> dict[str, Any]:
    """`given` with the judge's documented defaults where a domain has no fitted preset of it
    (a lab's own domain), saying on stderr that the participant is then uncalibrated.

    A design over several domains cannot mix a calibrated and an uncalibrated one (one set of
    overrides applies to all): ValueError."""
    # deferred: loads scipy
    from app.learning.humans import PARAMS, has_preset, uncalibrated_defaults

    kind = given.get("model")
    if kind not in PARAMS or set(PARAMS[kind]) <= set(given):
        return given
    missing = [d for d in domains if not has_preset(d, kind)]
    if not missing:
        return given
    if len(missing) < len(domains):
        raise ValueError(f"domain(s) {', '.join(missing)} have no {kind} preset and the others "
                         "do; plan them separately, or fit one with bench/calibrate.py --targets")
    for name in missing:
        print(f"implied {command}: the simulated participant is uncalibrated on domain {name!r} "
              f"(no {kind} preset): using the documented defaults (docs/learning_sim.md, "
              "\"Domains without paper targets\"); fit one to your pilot with "
              "`implied evaluate --targets-out F` and `bench/calibrate.py --targets F`",
              file=sys.stderr)
    return {**uncalibrated_defaults(kind), **given}


def judge_record(domains: Sequence[str], model: dict[str, Any]) -> dict[str, Any]:
    """Which judge produced the simulated participants, its preset version and whether it was
    calibrated on each domain (written into the results)."""
    # deferred: loads scipy
    from app.learning.humans import PARAMS, has_preset, preset_version

    kind = model.get("model", "random_utility")
    return {"model": kind,
            "preset_version": {d: preset_version(d, kind) for d in domains},
            "calibrated": {d: kind in PARAMS and has_preset(d, kind) for d in domains}}


def _cell(stat: dict[str, Any]) -> str:
    """'0.71 ± 0.06' (or 'n/a')."""
    if stat["mean"] is None:
        return "n/a"
    return f"{stat['mean']:.2f} ± {stat['se'] or 0.0:.2f}"


# (JSON key, column head) of the printed table: Table 1's columns and the four F1 readings
COLUMNS = (("f1", "F1 ↑"), ("f1_macro", "F1 macro ↑"), ("f1_weighted", "F1 weighted ↑"),
           ("accuracy", "Accuracy ↑"), ("l2", "L2 Error ↓"), ("conflict", "Conflict Prop. ↓"))


def table(result: dict[str, Any]) -> str:
    """The results laid out like the paper's Table 1 (one domain), with the F1 variants added."""
    head = f"{'Implication':<13}" + "".join(f"{title:>18}" for _, title in COLUMNS)
    lines = [
        f"{result['domain']}: {result['participants']} participants, "
        f"evaluated at step {result['eval_step']} (earliest task completion)",
        head,
        "-" * len(head),
    ]
    for name, stats in result["methods"].items():
        lines.append(f"{NAMES[name]:<13}" + "".join(f"{_cell(stats[key]):>18}"
                                                    for key, _ in COLUMNS))
    return "\n".join(lines)


def _schema(result: dict[str, Any], cohort: Any, stats: dict[str, Any]) -> dict[str, Any]:
    """The issue's JSON schema, plus what produced it (seed, episodes, human model, learner),
    the simulated humans' behaviour statistics and the online conditions' counts."""
    # deferred: loads joblib, scipy
    from app.learning.metrics import F1_NAMES
    from app.learning.replay import SUMMARY_METRICS

    keep = (*SUMMARY_METRICS, *(f"{name}_curve" for name in F1_NAMES))
    methods = {m: {k: v[k] for k in keep} for m, v in result["methods"].items()}
    learner = {**cohort.config, "implication": cohort.condition}  # per participant: conditions
    # looked up when called (tests replace it)
    from app.domains.fingerprint import fingerprint

    provenance = {"seed": cohort.seed, "episodes": len(cohort.participants[0].episodes),
                  "human_model": cohort.human_model,
                  "judge": judge_record([cohort.domain], cohort.human_model), "learner": learner,
                  "domain_fingerprint": fingerprint(get_plugin(cohort.domain))}
    return {**{k: result[k] for k in ("domain", "participants", "eval_step")}, "methods": methods,
            **provenance, "human_stats": stats, "conditions": cohort.conditions()}


def llm_client(methods: Sequence[str]) -> Any:
    """The LLMClient from settings when an LLM method is asked for (None otherwise)."""
    if not any(m.startswith("llm") for m in methods):
        return None
    # deferred: loads httpx, scipy
    from app.learning.llm import LLMClient

    settings = Settings()
    if not settings.llm_base_url:
        raise ValueError("LLM methods need IMPLIED_LLM_BASE_URL (and _MODEL, _API_KEY) set")
    return LLMClient(settings.llm_base_url, settings.llm_model, settings.llm_api_key or "",
                     settings.llm_timeout)


def _behaviour(stats: dict[str, Any]) -> str:
    """The simulated humans' statistics next to what the presets were fitted to (sec. 3)."""
    def cell(stat: dict[str, Any]) -> str:
        return "n/a" if stat["mean"] is None else f"{stat['mean']:.2f} ± {stat['se'] or 0.0:.2f}"

    ts, ls = stats["timestep_inconsistency"], stats["label_inconsistency"]
    imp = stats["implicit"]
    return (f"simulated labels vs fixed rule: timestep inconsistency {cell(ts)}, label "
            f"inconsistency {cell(ls)} (implicit {cell(imp['timestep_inconsistency'])} / "
            f"{cell(imp['label_inconsistency'])}); robot rejection rate "
            f"{cell(stats['robot_rejection_rate'])}")


def too_many_episodes(command: str, domain: Any, episodes: int) -> bool:
    """Whether `episodes` exceeds the domain's initial states (then says so on stderr)."""
    if episodes <= len(domain.initial_state_ids):
        return False
    print(f"implied {command}: error: --episodes {episodes} exceeds the "
          f"{len(domain.initial_state_ids)} initial states of {domain.NAME}", file=sys.stderr)
    return True


def warn_preset(command: str, domains: Sequence[str], given: dict[str, Any]) -> None:
    """On stderr: each domain whose installed behaviour is not the one its preset was fitted on."""
    # deferred: loads scipy
    from app.learning.humans import preset_warning

    for name in domains:
        line = preset_warning(name, given)
        if line:
            print(f"implied {command}: {line}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Simulate, replay, print the table, write the JSON; 2 on arguments the domain rejects."""
    # deferred: loads joblib, scipy
    from app.evaluation.parallel import cluster, runner, scheduler_address
    from app.learning.learner import LearnerConfig
    from app.learning.replay import replay
    from app.learning.simulate import human_stats, simulate_cohort

    domain = get_domain(args.domain)
    if too_many_episodes("simulate", domain, args.episodes):
        return 2
    given = human_overrides(args)
    warn_preset("simulate", [args.domain], given)
    given = uncalibrated("simulate", [args.domain], given)
    progress = not args.quiet
    try:
        llm = llm_client(args.methods)
        config = LearnerConfig(criterion=args.criterion, gp_variance=args.gp_variance,
                               gp_scope=args.gp_scope)
        with cluster(scheduler_address(args.dask_scheduler)):
            cohort = simulate_cohort(
                domain, args.participants, args.episodes, args.seed, config,
                given, max_steps=args.max_steps, condition=args.condition,
                runner=runner(args.n_jobs, "participants", progress))
            result = replay(cohort, args.methods, seed=args.seed, n_jobs=args.n_jobs, llm=llm,
                            runner=runner(args.n_jobs, "replays", progress))
    except ValueError as exc:
        print(f"implied simulate: error: {exc}", file=sys.stderr)
        return 2
    result = _schema(result, cohort, human_stats(domain, cohort))
    print(_behaviour(result["human_stats"]))
    print(f"online conditions: {result['conditions']}")
    print(table(result))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0
