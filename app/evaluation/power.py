"""Power analysis for a planned study: how often would it detect a difference between two methods?

For each planned size N, S simulated cohorts (calibrated simulated humans, `app.learning.simulate`)
are analysed as the report analyses the study, and the power is the share of cohorts with p < α,
with its Clopper–Pearson 95 % CI; the output also gives the spread (SD) of the contrast across
cohorts next to the standard error the model claims, the metric's SD, the standardised effect and
the smallest N reaching the target power.

* ``between`` (Study A, online; the report's section 3): N participants per arm teach a robot
  that learns online with method A, N others one learning with method B; every participant plays
  every task of the design (``domain`` may list several, comma-separated). The metric (L2 or
  conflict) is read from the belief after the update at each task's earliest task-completion step
  (the largest block step every participant reached), and the model is the report's
  (`app.evaluation.live.lme`): metric ~ 0 + task + task:condition + (1 | participant), REML; with
  one task it is OLS, metric ~ condition, exactly as the report falls back. The tested contrast is
  each task's condition effect (one power row per task). Preferences: ``random`` (default) — each
  simulated participant picks a preference option at random, as real participants choose their
  own, and the report's model applies as is; ``balanced`` — the options cycle within each arm
  (a stratified design), and the model adds the option as a fixed effect per task (modelled
  stratification; without it the test is conservative, issue 21).
* ``within`` (sec. 5.1, the offline comparison): N participants are simulated as Study A ran them
  (`condition`, default half Fixed-Rule / half Human online) and every participant's data is
  replayed under both methods; one value per participant and method at the earliest
  task-completion step (any `REPLAY_METRICS` metric), metric ~ 1 + method + (1 | participant).

A null check (``calibrate``: the reference method in both arms of a between design) reports the
rejection rate, which a calibrated test holds at α within its CI.

Every cohort is an independent job seeded from (seed, N, s), so results do not depend on where
the jobs run (`app.evaluation.parallel`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from app.learning.learner import LearnerConfig
from app.learning.metrics import F1_NAMES

DESIGNS = ("between", "within")
PREFERENCES = ("random", "balanced")
PURPOSE_PREFERENCE = 31  # seed_rng purpose of a simulated participant's preference choice
REPLAY_METRICS = (*F1_NAMES, "l2", "conflict")
ONLINE_METRICS = ("l2", "conflict")
ONLINE_METHODS = ("fixed", "human", "implied", "no_prior", "implied_knn")


@dataclass(frozen=True)
class Design:
    """A planned study: what is compared, how, with how many participants, and how often."""

    domain: str
    sizes: tuple[int, ...]  # participants per condition (within: participants in all)
    methods: tuple[str, str]  # (reference, other)
    metric: str = "l2"
    design: str = "within"
    episodes: int = 3
    cohorts: int = 100  # S per size
    seed: int = 0
    alpha: float = 0.05
    condition: str = "mixed"  # within: how the data were collected online
    human_model: dict[str, Any] = field(default_factory=dict)
    config: LearnerConfig = field(default_factory=LearnerConfig)
    max_steps: int = 150
    preferences: str = "random"  # between: how participants' preference options are drawn
    target: float = 0.8  # the power to plan for (smallest N reaching it)

    @property
    def domains(self) -> tuple[str, ...]:
        """The tasks of the design (``domain`` may name several, comma-separated)."""
        return tuple(d.strip() for d in self.domain.split(",") if d.strip())

    def __post_init__(self) -> None:
        if self.design not in DESIGNS:
            raise ValueError(f"unknown design {self.design!r}; valid: {', '.join(DESIGNS)}")
        allowed = REPLAY_METRICS if self.design == "within" else ONLINE_METRICS
        if self.metric not in allowed:
            raise ValueError(f"metric {self.metric!r} is not available for a {self.design} "
                             f"design; valid: {', '.join(allowed)}")
        if len(self.methods) != 2:
            raise ValueError(f"need exactly two methods to compare, got {list(self.methods)}")
        if self.design == "between":
            bad = [m for m in self.methods if m not in ONLINE_METHODS]
            if bad:
                raise ValueError(f"method(s) {bad} cannot learn online; valid for a between "
                                 f"design: {', '.join(ONLINE_METHODS)}")
        if self.design == "within" and self.methods[0] == self.methods[1]:
            raise ValueError("a within design needs two different methods (the same method "
                             "replays identically); use --design between for a null check")
        if not self.sizes or min(self.sizes) < 2 or self.cohorts < 1:
            raise ValueError("sizes must be >= 2 participants and cohorts >= 1")
        if not 0.0 < self.alpha < 1.0:
            raise ValueError(f"alpha must lie in (0, 1), got {self.alpha!r}")
        if not 0.0 < self.target < 1.0:
            raise ValueError(f"target power must lie in (0, 1), got {self.target!r}")
        if self.preferences not in PREFERENCES:
            raise ValueError(f"unknown preferences {self.preferences!r}; valid: "
                             f"{', '.join(PREFERENCES)}")
        if self.design == "within" and len(self.domains) != 1:
            raise ValueError("a within design compares methods on one task; name one domain")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able record of the design."""
        out = asdict(self)
        out["config"] = self.config.to_dict()
        return out


def cohort_seed(seed: int, size: int, index: int) -> int:
    """A 32-bit seed per (design seed, size, cohort index)."""
    return int(np.random.SeedSequence([seed, size, index]).generate_state(1)[0])


def lme_test(rows: Sequence[tuple[str, str, float]], reference: str) -> dict[str, Any]:
    """Within design: metric ~ 1 + method + (1 | participant); rows are (participant, method,
    value). Returns the contrast (other − `reference`), its SE, two-sided p and the model."""
    rows = [r for r in rows if r[2] is not None and math.isfinite(r[2])]
    endog = np.array([v for _, _, v in rows], float)
    exog = np.column_stack([np.ones(len(rows)), [m != reference for _, m, _ in rows]])
    groups = [p for p, _, _ in rows]
    repeated = len(set(groups)) < len(groups)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # boundary fits and convergence notes are expected
            if repeated:
                from statsmodels.regression.mixed_linear_model import MixedLM

                fit = MixedLM(endog, exog, groups=np.array(groups)).fit(reml=True)
            else:
                from statsmodels.regression.linear_model import OLS

                fit = OLS(endog, exog).fit()
            p, coef, se = float(fit.pvalues[1]), float(fit.params[1]), float(fit.bse[1])
        return {"coef": coef, "se": se if math.isfinite(se) else None,
                "p": p if math.isfinite(p) else None, "model": "lme" if repeated else "ols"}
    except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. a constant metric
        return {"coef": None, "se": None, "p": None, "model": f"not estimable: {exc}"}


def _within_trial(design: Design, size: int, seed: int) -> list[dict[str, Any]]:
    """Sec. 5.1: one cohort replayed under both methods; the paired contrast on one task."""
    from app.domains import get_domain
    from app.learning.replay import replay
    from app.learning.simulate import simulate_cohort

    ref, other = design.methods
    cohort = simulate_cohort(get_domain(design.domain), size, design.episodes, seed,
                             design.config, design.human_model, max_steps=design.max_steps,
                             condition=design.condition)
    result = replay(cohort, (ref, other), seed=seed, conflict=design.metric == "conflict")
    values = {m: result["methods"][m]["per_participant"][design.metric] for m in (ref, other)}
    rows = [(str(i), m, v) for m in (ref, other) for i, v in enumerate(values[m])]
    pairs = [b - a for a, b in zip(values[ref], values[other], strict=True)
             if a is not None and b is not None and math.isfinite(a) and math.isfinite(b)]
    sd = float(np.std(pairs, ddof=1)) if len(pairs) > 1 else None  # of paired differences
    return [{"task": design.domain, **lme_test(rows, ref), "metric_sd": sd}]


def _options(design: Design, domain: Any, size: int, seed: int, task: int, arm: int
             ) -> list[str]:
    """The arm's participants' preference options: chosen at random, or cycled (balanced)."""
    from app.learning.policy import seed_rng

    names = list(domain.preference_options)
    if design.preferences == "balanced":
        return [names[i % len(names)] for i in range(size)]
    rng = seed_rng(cohort_seed(seed, task, arm), PURPOSE_PREFERENCE, 0)
    return [names[i] for i in rng.integers(len(names), size=size)]


def _block_values(domain: Any, participant: Any, step: int, metric: str, gamma: float
                  ) -> float:
    """The metric of the belief after the update at block step `step` (the report's value)."""
    from app.learning import metrics

    estimates = [s.estimate for e in participant.episodes for s in e.steps]
    est, w = np.asarray(estimates[step], float), np.asarray(participant.w_true, float)
    if metric == "l2":
        return float(metrics.l2_error(est, w))
    return float(metrics.conflict_proportion(domain, est, w, gamma))


def _between_trial(design: Design, size: int, seed: int) -> list[dict[str, Any]]:
    """Study A online: two arms, every participant on every task, the report's model."""
    from app.domains import get_domain
    from app.evaluation.live import lme
    from app.learning.simulate import simulate_cohort

    tasks: dict[str, dict] = {}
    for t, name in enumerate(design.domains):
        domain = get_domain(name)
        arms = []
        for arm, method in enumerate(design.methods):  # the arms' participants are different
            options = _options(design, domain, size, seed, t, arm)
            arms.append((options, simulate_cohort(
                domain, size, design.episodes, cohort_seed(seed, t, arm), design.config,
                design.human_model, options=options, max_steps=design.max_steps,
                condition=method)))
        step = min(sum(len(e.steps) for e in p.episodes)
                   for _, c in arms for p in c.participants) - 1  # earliest completion step
        if step < 0:
            return [{"task": n, "coef": None, "se": None, "p": None, "metric_sd": None,
                     "model": "not estimable: no step taken"} for n in design.domains]
        conditions = {}
        for arm, (options, c) in enumerate(arms):
            conditions["AB"[arm]] = {
                "implication": design.methods[arm],
                "participants": [f"{arm}:{p.participant}" for p in c.participants],
                "values": {design.metric: [_block_values(domain, p, step, design.metric,
                                                         design.config.gamma)
                                           for p in c.participants]},
                "strata": options if design.preferences == "balanced" else None}
        tasks[name] = {"conditions": conditions, "step": step}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fit records its own warnings
        test = lme(tasks, design.metric)
    out = []
    for name, task in tasks.items():
        values = [np.asarray(c["values"][design.metric], float)
                  for c in task["conditions"].values()]
        sd = math.sqrt(np.mean([np.var(v, ddof=1) for v in values]))  # pooled within arm
        term = next(iter(c for c in test["contrasts"].values() if c["task"] == name), {})
        sign = 1.0 if test.get("reference", {}).get(name) == "A" else -1.0  # always B − A
        coef = term.get("coef")
        out.append({"task": name, "coef": None if coef is None else sign * coef,
                    "se": term.get("se"), "p": term.get("p"), "metric_sd": sd,
                    "step": task["step"], "model": _model_name(test),
                    "flags": (test["fit"] or {}).get("flags", [])})
    return out


def _model_name(test: dict[str, Any]) -> str:
    """lme | ols | not estimable: which of the report's fits ran."""
    if not test["fit"] or test["fit"].get("error"):
        return "not estimable"
    return "lme" if "MixedLM" in test["model"] else "ols"


def trial(design: Design, size: int, index: int) -> dict[str, Any]:
    """One simulated cohort of `size` analysed as planned: per task the contrast, SE, p."""
    seed = cohort_seed(design.seed, size, index)
    run = _within_trial if design.design == "within" else _between_trial
    return {"size": size, "cohort": index, "seed": seed, "tests": run(design, size, seed)}


def jobs(design: Design) -> list[Callable[[], dict[str, Any]]]:
    """Every (size, cohort) trial as an independent zero-argument job."""
    return [partial(trial, design, n, s) for n in design.sizes for s in range(design.cohorts)]


def _ci(hits: int, n: int) -> list[float] | None:
    """Clopper–Pearson 95 % interval of hits / n."""
    from scipy.stats import binomtest

    if not n:
        return None
    ci = binomtest(hits, n).proportion_ci(0.95, method="exact")
    return [float(ci.low), float(ci.high)]


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _row(design: Design, size: int, task: str, tests: list[dict[str, Any]]) -> dict[str, Any]:
    """Power and calibration figures of one (size, task) over its cohorts."""
    ps = [t["p"] for t in tests if t["p"] is not None]
    hits = sum(p < design.alpha for p in ps)
    coefs = [t["coef"] for t in tests if t["coef"] is not None]
    ses = [t["se"] for t in tests if t.get("se") is not None]
    sds = [t["metric_sd"] for t in tests if t.get("metric_sd")]
    spread = float(np.std(coefs, ddof=1)) if len(coefs) > 1 else None
    mean, sd = _mean(coefs), _mean(sds)
    return {
        "size": size, "task": task, "cohorts": len(tests), "estimable": len(ps),
        "significant": hits, "power": hits / len(ps) if ps else None, "ci": _ci(hits, len(ps)),
        "mean_contrast": mean, "contrast_sd": spread, "mean_se": _mean(ses),
        "se_over_sd": (_mean(ses) / spread) if ses and spread else None,
        "metric_sd": sd, "standardised": (mean / sd) if mean is not None and sd else None,
        "models": sorted({t["model"] for t in tests}),
    }


def summarise(design: Design, trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per size and task: power with its CI, contrast mean and SD, the model's mean SE, the
    metric's SD and standardised effect; the smallest N reaching the target power; and for a
    null design (same method twice) the calibration verdict."""
    rows = []
    for n in design.sizes:
        mine = [t for t in trials if t["size"] == n]
        for task in design.domains:
            rows.append(_row(design, n, task, [x for t in mine for x in t["tests"]
                                                if x["task"] == task]))
    plan = {}
    for task in design.domains:
        reached = [r for r in rows if r["task"] == task and (r["power"] or 0) >= design.target]
        plan[task] = reached[0]["size"] if reached else None
    out = {"design": design.to_dict(), "power": rows, "smallest_n": plan,
           "trials": list(trials)}
    if design.methods[0] == design.methods[1]:
        out["calibration"] = [{"size": r["size"], "task": r["task"], "rate": r["power"],
                               "ci": r["ci"], "se_over_sd": r["se_over_sd"],
                               "contains_alpha": bool(r["ci"] and
                                                      r["ci"][0] <= design.alpha <= r["ci"][1])}
                              for r in rows]
    return out


def _f(x: float | None, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def table(result: dict[str, Any]) -> str:
    """The power table: one row per planned size and task, then the plan (or calibration)."""
    d = result["design"]
    ref, other = d["methods"]
    lines = [f"{d['domain']}, {d['design']} design, {other} vs {ref} on {d['metric']}, "
             f"{d['episodes']} episode(s) per task, preferences {d.get('preferences', 'random')}"
             f", α = {d['alpha']}, {d['cohorts']} cohorts per size",
             f"{'N':>4} {'task':<14}{'power':>6}{'95 % CI':>15}{'contrast':>10}{'SD':>8}"
             f"{'mean SE':>9}{'SE/SD':>7}{'metric SD':>10}{'d':>7}{'estimable':>10}"]
    for r in result["power"]:
        ci = "n/a" if r["ci"] is None else f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}]"
        lines.append(f"{r['size']:>4} {r['task']:<14}{_f(r['power'], '.2f'):>6}{ci:>15}"
                     f"{_f(r['mean_contrast'], '+.3f'):>10}{_f(r['contrast_sd'], '.3f'):>8}"
                     f"{_f(r['mean_se'], '.3f'):>9}{_f(r['se_over_sd'], '.2f'):>7}"
                     f"{_f(r['metric_sd'], '.3f'):>10}{_f(r['standardised'], '+.2f'):>7}"
                     f"{r['estimable']:>6}/{r['cohorts']}")
    lines.append("contrast: mean over cohorts of the tested coefficient (other − reference); SD: "
                 "its spread over cohorts; mean SE: the SE the model reports (≈ SD when "
                 "calibrated); d: contrast / metric SD (pooled within arm).")
    if "calibration" in result:
        for c in result["calibration"]:
            verdict = "contains" if c["contains_alpha"] else "DOES NOT contain"
            ci = "n/a" if c["ci"] is None else f"[{c['ci'][0]:.3f}, {c['ci'][1]:.3f}]"
            lines.append(f"null check N = {c['size']} {c['task']}: rejection rate "
                         f"{_f(c['rate'], '.3f')}, 95 % CI {ci} {verdict} α = {d['alpha']}; "
                         f"mean SE / SD of the contrast {_f(c['se_over_sd'], '.2f')}")
    else:
        for task, n in result["smallest_n"].items():
            lines.append(f"smallest N reaching power {d['target']} ({task}): "
                         + (str(n) if n else f"not reached up to N = {max(d['sizes'])}"))
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> Path:
    """Power against N with its 95 % CI, one line per task (power.svg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result["design"]
    fig, ax = plt.subplots(figsize=(4.2, 3.2), dpi=120)
    for task in dict.fromkeys(r["task"] for r in result["power"]):
        rows = [r for r in result["power"] if r["task"] == task and r["power"] is not None]
        sizes = [r["size"] for r in rows]
        power = np.array([r["power"] for r in rows])
        low = power - np.array([r["ci"][0] for r in rows])
        high = np.array([r["ci"][1] for r in rows]) - power
        ax.errorbar(sizes, power, yerr=[low, high], marker="o", capsize=3, label=task)
    ax.axhline(d.get("target", 0.8), ls=":", color="grey", lw=1, label="target")
    ax.axhline(d["alpha"], ls="--", color="k", lw=1, label=f"α = {d['alpha']}")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("participants per condition")
    ax.set_ylabel("power")
    ax.set_title(f"{d['domain']}: {d['methods'][1]} vs {d['methods'][0]} ({d['metric']})",
                 fontsize=9)
    ax.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with matplotlib.rc_context({"svg.hashsalt": "implied-power"}):
        fig.savefig(path, metadata={"Date": None})  # same result, same bytes
    plt.close(fig)
    return path
