"""Power analysis for a planned study: how often would it detect a difference between two methods?

For each planned size N, S simulated cohorts (calibrated simulated humans, `app.learning.simulate`)
are analysed as the paper analyses its studies, with a linear mixed-effects model
metric ~ 1 + method + (1 | participant) (statsmodels MixedLM, REML, Wald test of the method
contrast), and the power is the share of cohorts with p < α, with its Clopper–Pearson 95 % CI.

* ``within`` (sec. 5.1, the offline comparison): N participants are simulated as Study A ran them
  (`condition`, default half Fixed-Rule / half Human online) and every participant's data is
  replayed under both methods; one value per participant and method at the earliest
  task-completion step (any `REPLAY_METRICS` metric).
* ``between`` (Study A / B, online): N participants teach a robot learning online with method A,
  N others one learning with method B; the metric (L2 or conflict) is read from the robot's
  estimate at the end of each episode, so a participant contributes one value per episode. With a
  single episode the random intercept is not identifiable and the test is OLS (noted per result).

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

    def to_dict(self) -> dict[str, Any]:
        """JSON-able record of the design."""
        out = asdict(self)
        out["config"] = self.config.to_dict()
        return out


def cohort_seed(seed: int, size: int, index: int) -> int:
    """A 32-bit seed per (design seed, size, cohort index)."""
    return int(np.random.SeedSequence([seed, size, index]).generate_state(1)[0])


def lme_test(rows: Sequence[tuple[str, str, float]], reference: str) -> dict[str, Any]:
    """metric ~ 1 + arm + (1 | participant); rows are (participant, arm, value).

    The arm is the method (within) or the group (between: "A", "B", so that a null check with
    the same method twice still has two arms).

    Returns the contrast (other arm − `reference`), its two-sided p and the model used ("lme", or
    "ols" when no participant has two values); p None when not estimable.
    """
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
            p, coef = float(fit.pvalues[1]), float(fit.params[1])
        return {"coef": coef, "p": p if math.isfinite(p) else None,
                "model": "lme" if repeated else "ols"}
    except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. a constant metric
        return {"coef": None, "p": None, "model": f"not estimable: {exc}"}


def _episode_metric(domain: Any, participant: Any, metric: str, gamma: float) -> list[float]:
    """The online robot's metric after each of a participant's episodes."""
    from app.learning import metrics

    w = np.asarray(participant.w_true)
    out = []
    for e in participant.episodes:
        est = np.asarray(e.estimate)
        out.append(metrics.l2_error(est, w) if metric == "l2"
                   else metrics.conflict_proportion(domain, est, w, gamma))
    return out


def trial(design: Design, size: int, index: int) -> dict[str, Any]:
    """One simulated cohort of `size` analysed as planned: the contrast and its p-value."""
    from app.domains import get_domain
    from app.learning.replay import replay
    from app.learning.simulate import simulate_cohort

    domain = get_domain(design.domain)
    seed = cohort_seed(design.seed, size, index)
    ref, other = design.methods
    rows: list[tuple[str, str, float]] = []
    if design.design == "within":
        cohort = simulate_cohort(domain, size, design.episodes, seed, design.config,
                                 design.human_model, max_steps=design.max_steps,
                                 condition=design.condition)
        result = replay(cohort, (ref, other), seed=seed, conflict=design.metric == "conflict")
        for m in (ref, other):
            values = result["methods"][m]["per_participant"][design.metric]
            rows += [(str(i), m, v) for i, v in enumerate(values)]
    else:
        for arm, m in enumerate((ref, other)):  # the arms' participants are different people
            arm_seed = cohort_seed(seed, size, arm)
            cohort = simulate_cohort(domain, size, design.episodes, arm_seed, design.config,
                                     design.human_model, max_steps=design.max_steps,
                                     condition=m)
            for p in cohort.participants:
                rows += [(f"{arm}:{p.participant}", "AB"[arm], v)
                         for v in _episode_metric(domain, p, design.metric, design.config.gamma)]
    test = lme_test(rows, ref if design.design == "within" else "A")
    return {"size": size, "cohort": index, "seed": seed, **test}


def jobs(design: Design) -> list[Callable[[], dict[str, Any]]]:
    """Every (size, cohort) trial as an independent zero-argument job."""
    return [partial(trial, design, n, s) for n in design.sizes for s in range(design.cohorts)]


def summarise(design: Design, trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Power per size (share of p < α, Clopper–Pearson 95 % CI) and the mean contrast."""
    from scipy.stats import binomtest

    rows = []
    for n in design.sizes:
        mine = [t for t in trials if t["size"] == n]
        ps = [t["p"] for t in mine if t["p"] is not None]
        hits = sum(p < design.alpha for p in ps)
        ci = binomtest(hits, len(ps)).proportion_ci(0.95, method="exact") if ps else None
        coefs = [t["coef"] for t in mine if t["coef"] is not None]
        rows.append({
            "size": n, "cohorts": len(mine), "estimable": len(ps), "significant": hits,
            "power": hits / len(ps) if ps else None,
            "ci": [float(ci.low), float(ci.high)] if ci else None,
            "mean_contrast": float(np.mean(coefs)) if coefs else None,
            "models": sorted({t["model"] for t in mine}),
        })
    return {"design": design.to_dict(), "power": rows, "trials": list(trials)}


def table(result: dict[str, Any]) -> str:
    """The power table: one row per planned size."""
    d = result["design"]
    ref, other = d["methods"]
    lines = [f"{d['domain']}, {d['design']} design, {other} vs {ref} on {d['metric']}, "
             f"{d['episodes']} episode(s), α = {d['alpha']}, {d['cohorts']} cohorts per size",
             f"{'N':>4}{'power':>8}{'95 % CI':>16}{'mean contrast':>16}{'estimable':>11}"]
    for r in result["power"]:
        power = "n/a" if r["power"] is None else f"{r['power']:.2f}"
        ci = "n/a" if r["ci"] is None else f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}]"
        contrast = "n/a" if r["mean_contrast"] is None else f"{r['mean_contrast']:+.3f}"
        lines.append(f"{r['size']:>4}{power:>8}{ci:>16}{contrast:>16}"
                     f"{r['estimable']:>6}/{r['cohorts']}")
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> Path:
    """Power against N with its 95 % CI (power.svg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["power"] if r["power"] is not None]
    d = result["design"]
    fig, ax = plt.subplots(figsize=(4.2, 3.2), dpi=120)
    sizes = [r["size"] for r in rows]
    power = np.array([r["power"] for r in rows])
    low = power - np.array([r["ci"][0] for r in rows])
    high = np.array([r["ci"][1] for r in rows]) - power
    ax.errorbar(sizes, power, yerr=[low, high], marker="o", capsize=3, color="#FF7F0E")
    ax.axhline(0.8, ls=":", color="grey", lw=1, label="0.8")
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
