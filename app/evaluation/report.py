"""Write an Evaluation as report/: report.json, report.html and F1, weighted-F1, L2 plots."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
from jinja2 import Environment, FileSystemLoader, select_autoescape

from app.evaluation.methods import NAMES
from app.evaluation.plots import metric_over_time, per_trial
from app.evaluation.run import Evaluation
from app.evaluation.stats import holm

TEMPLATES = Path(__file__).parent / "templates"
TABLE_TITLES = {
    "both": "Table 1: explicit and implicit feedback",
    "explicit": "Table 2: explicit feedback only",
    "implicit": "Table 3: implicit feedback only",
}
# Metric columns in table order; the F1 variants appear when the evaluation computed them.
METRICS = {
    "f1": ("F1 ↑", "binary F1, accepted = positive"),
    "f1_macro": ("F1 macro ↑", "mean of the accepted and rejected F1"),
    "f1_weighted": ("F1 weighted ↑", "F1 per class weighted by its support"),
    "accuracy": ("Accuracy ↑", "share of unchosen-action labels matched"),
    "l2": ("L2 error ↓", "‖ŵ − w_true‖"),
    "conflict": ("Conflict ↓", "rollout conflict proportion"),
}
PARAM_NAMES = {"signal_variance": "σ_l²", "bias_variance": "σ_b²", "knn_k": "k"}
VARIANT_WORDS = {"both": "explicit and implicit feedback", "explicit": "explicit feedback only",
                 "implicit": "implicit feedback only"}
# what a fit's diagnostic flag means for a reader, and what to do about it (issue 21 item 9)
FLAG_HELP = {
    "MLE on boundary": (
        "The participant random-intercept variance was estimated at 0 (the REML optimum lies on "
        "the boundary of its range): the data show no between-participant differences beyond "
        "the residual noise. The mixed model then reduces to ordinary least squares on the "
        "pooled observations, so coefficients and SEs are the OLS ones. This is common with "
        "few participants or small differences between them and does not bias the "
        "coefficients; if participants do differ, the SEs and p-values are too small. Advice: "
        "read the contrast as an OLS estimate, do not interpret the variance, and confirm a "
        "borderline p with more participants or a permutation test over participants."),
    "failed to converge": (
        "The optimiser stopped before converging: the estimates may not be the REML optimum. "
        "Advice: treat the contrast as unreliable; more participants usually fix it."),
    "singular": (
        "The random-effect covariance is singular (as on the boundary): see MLE on boundary."),
    "Hessian not positive definite": (
        "The likelihood's curvature could not give standard errors reliably: the SE and p of "
        "this fit are not trustworthy. Advice: do not report its p-value; collect more data."),
    "not estimable": (
        "The model could not be fitted (e.g. a metric constant across methods): no test."),
}
LIVE_NAMES = {"fixed": "Fixed-Rule", "human": "Human-Implication"}


def _clean(obj):
    """Replace nan/inf by None so the JSON is standard."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float | np.floating) and not math.isfinite(float(obj)):
        return None
    if isinstance(obj, np.floating | np.integer):
        return obj.item()
    return obj


def _caption(what: str, task: str, step: int, n: int, extra: str = "") -> str:
    """A figure caption: what is plotted, the task, the read-out step, N, mean ± SE bands."""
    return (f"{what}; task {task}. Lines: mean over the N = {n} participants; bands: ± one "
            f"standard error; dashed line: the earliest completion step (step {step + 1}), "
            f"where the tables read the metrics.{extra}")


REPLAY_WHAT = {
    "f1": "F1 of the derived labels of unchosen actions against the participant's own labels "
          "(accepted = positive), over the block's timesteps, per implication method replayed "
          "on the recorded interactions",
    "f1_weighted": "Support-weighted F1 of the derived labels of unchosen actions against the "
                   "participant's own labels, over the block's timesteps, per implication method "
                   "replayed on the recorded interactions",
    "l2": "L2 error ‖ŵ − w_true‖ of the replayed belief over the block's timesteps, per "
          "implication method",
}


def write_plots(result: Evaluation, out: Path) -> list[tuple[Path, str]]:
    """F1 over time per method (Figure 3 style; Human excluded) and L2 over time, per variant;
    each figure with its caption."""
    paths = []
    variants = sorted({c.variant for c in result.curves if not c.variant.startswith("tau")})
    for task, step in result.eval_steps.items():
        for variant in variants:
            for metric, label in (("f1", "F1 (unchosen actions)"),
                                  ("f1_weighted", "weighted F1 (unchosen actions)"),
                                  ("l2", "L2 error")):
                series = {
                    m: [getattr(c, metric) for c in result.curves_for(task, variant, m)]
                    for m in result.methods
                    if not (metric.startswith("f1") and m == "human")
                }
                series = {m: rows for m, rows in series.items() if rows}
                if not series:
                    continue
                caption = _caption(f"{REPLAY_WHAT[metric]} ({VARIANT_WORDS.get(variant, variant)})",
                                   task, step, max(len(r) for r in series.values()),
                                   " Human-Implication is not shown: its labels are the ground "
                                   "truth." if metric.startswith("f1") else "")
                paths += [(p, caption) for p in metric_over_time(
                    series, step, f"{task} ({variant})", label,
                    out / "plots" / f"{metric}_{task}_{variant}",
                )]
    return paths


def _fmt(cell: dict | None) -> str:
    if not cell or cell.get("mean") is None or not math.isfinite(cell["mean"]):
        return "–"
    se = cell.get("se")
    return f"{cell['mean']:.2f} ± {se:.2f}" if se is not None and math.isfinite(se) else (
        f"{cell['mean']:.2f}"
    )


def _fmt_p(test: dict | None) -> str:
    if not test or test.get("p") is None:
        return "–"
    holm_p = f" (Holm {test['p_holm']:.2g})" if test.get("p_holm") is not None else ""
    return f"{test['p']:.3g}{holm_p}" + (" ⚠" if test.get("flags") else "")


def adjust_pvalues(data: dict) -> dict[str, int]:
    """Holm-adjust each family of tests in place (``p_holm`` beside every ``p``); the sizes.

    Families: every contrast of section 5.1 (Tables 1-4: every task, metric and method
    together), the section 3 live contrasts, and the section 5.2 within-subject terms.
    """
    replay = [test for _, test in _replay_tests(data)]
    live = [c for test in ((data.get("live") or {}).get("tests") or {}).values()
            for c in (test.get("contrasts") or {}).values()]
    within = [c for t in ((data.get("within") or {}).get("tasks") or {}).values()
              for test in (t.get("tests") or {}).values() if test.get("fit")
              for term, c in test["fit"]["terms"].items() if term != "intercept"]
    sizes = {}
    for name, family in (("replay", replay), ("live", live), ("within", within)):
        for test, p in zip(family, holm([t.get("p") for t in family]), strict=True):
            test["p_holm"] = p
        sizes[name] = sum(t.get("p") is not None for t in family)
    return sizes


def _replay_tests(data: dict):  # noqa: ANN202
    """(table, task, metric, method) and the test dict of every section 5.1 contrast."""
    tables = list(data["tables"].items()) + ([("tau", data["tau"])] if data.get("tau") else [])
    for variant, table in tables:
        for task, t in table.items():
            for metric, tests in t["tests"].items():
                for method, test in tests.items():
                    yield (variant, task, metric, method), test


def _num(x: float | None, digits: int = 3) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def theta(chosen: dict) -> str:
    """A chosen hyperparameter setting, short: ``σ_l²=1, σ_b²=0.2`` or ``k=5``."""
    return ", ".join(f"{PARAM_NAMES.get(k, k)}={v:g}" for k, v in sorted(chosen.items()))


def metrics_of(table: dict) -> list[str]:
    """The metric columns a table has, in `METRICS` order."""
    present = {m for t in table.values() for row in t["rows"].values() for m in row}
    return [m for m in METRICS if m in present]


def hyper_counts(selections: list[dict]) -> list[dict]:
    """Per task, feedback variant and method: each θ chosen and in how many folds."""
    counts: dict[tuple, dict[str, int]] = {}
    for s in selections:
        key = (s["task"], s["variant"], s["method"])
        label = theta(s["chosen"])
        counts.setdefault(key, {})
        counts[key][label] = counts[key].get(label, 0) + 1
    return [{"task": k[0], "variant": k[1], "method": k[2], "folds": sum(v.values()),
             "chosen": sorted(v.items(), key=lambda kv: (-kv[1], kv[0]))}
            for k, v in sorted(counts.items())]


def hyper_folds(selections: list[dict]) -> dict[str, dict]:
    """Per task: columns (variant, method), one row per held-out participant, θ per cell."""
    out: dict[str, dict] = {}
    for s in selections:
        task = out.setdefault(s["task"], {"columns": [], "rows": {}})
        col = (s["variant"], s["method"])
        if col not in task["columns"]:
            task["columns"].append(col)
        task["rows"].setdefault(s["held_out"], {})[col] = theta(s["chosen"])
    return out


def fits(data: dict) -> list[dict]:
    """Every mixed-model contrast of Tables 1-4 as one row: coefficient, SE, p, diagnostics."""
    return [{"table": variant, "task": task, "metric": metric, "method": method, **test}
            for (variant, task, metric, method), test in _replay_tests(data)]


def flags_seen(data: dict) -> list[tuple[str, int]]:
    """(flag, how many fits raised it) of every diagnostic flag in the report, `FLAG_HELP` order
    first (a section 5.1 fit counts once per contrast row it has in the fits table)."""
    seen = Counter(f for _, test in _replay_tests(data) for f in test.get("flags") or [])
    fitted = [*((data.get("live") or {}).get("tests") or {}).values(),
              *(test for t in ((data.get("within") or {}).get("tasks") or {}).values()
                for test in (t.get("tests") or {}).values())]
    seen.update(f for test in fitted for f in (test.get("fit") or {}).get("flags") or [])
    return [(f, seen[f]) for f in FLAG_HELP if f in seen] + sorted(
        (f, n) for f, n in seen.items() if f not in FLAG_HELP)


LIVE_WHAT = {
    "l2": "L2 error ‖ŵ − w_true‖ of the robot's belief as stored during each session (not a "
          "replay), per study condition, over the block's timesteps",
    "conflict": "Conflict proportion of the robot's stored belief (a rollout from every initial "
                "state), per study condition, at the marked timesteps",
}


def write_live_plots(result: Evaluation, out: Path) -> list[tuple[Path, str]]:
    """Section 3: live L2 and conflict per condition over the block steps, per task (each with
    its caption)."""
    paths = []
    for task, t in (result.live.get("tasks") or {}).items():
        rows = [r for r in result.live_curves if r["task"] == task]
        for metric, label, steps in (("l2", "L2 error (live belief)", None),
                                     ("conflict", "conflict proportion (live belief)",
                                      t["conflict_steps"])):
            series: dict[str, list[np.ndarray]] = {}
            names = {}
            for r in rows:
                key = r["implication"] or r["condition"]
                names[key] = LIVE_NAMES.get(r["implication"], r["condition"])
                values = r[metric] if steps else r[metric][: t["step"] + 1]
                series.setdefault(key, []).append(np.asarray(values, float))
            n = sum(c.get("n") or 0 for c in (t.get("conditions") or {}).values()) or len(rows)
            caption = _caption(LIVE_WHAT[metric], task, t["step"], n)
            paths += [(p, caption) for p in metric_over_time(
                series, t["step"], f"{task}: study conditions", label,
                out / "plots" / f"live_{metric}_{task}", steps=steps, names=names)]
    return paths


def write_within_plots(result: Evaluation, out: Path) -> dict[str, str]:
    """Section 5.2 per trial: one figure per task (L2 and rational rate per condition, trial)."""
    paths = {}
    for task, t in ((result.within or {}).get("tasks") or {}).items():
        if not t.get("trials"):
            continue
        names = {c: LIVE_NAMES.get(t["conditions"][c]["implication"], c) for c in t["trials"]}
        stem = out / "plots" / f"within_trials_{task}"
        per_trial(t["trials"], names, f"{task}: per trial (N = {t['n']})", stem)
        paths[task] = stem.with_suffix(".svg").relative_to(out).as_posix()
    return paths


def _figures(plots: list[tuple[Path, str]], out: Path) -> list[dict[str, str]]:
    """The SVG figures as {"src", "caption"} for the page (the PNGs stay beside them)."""
    return [{"src": p.relative_to(out).as_posix(), "caption": caption}
            for p, caption in plots if p.suffix == ".svg"]


def write_report(result: Evaluation, out: Path) -> dict[str, Path]:
    """Write report.json, plots and report.html into `out`; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    data = _clean(result.to_dict())
    data["multiplicity"] = {"method": "holm", "families": adjust_pvalues(data)}
    json_path = out / "report.json"
    json_path.write_text(json.dumps(data, indent=1))
    plots = write_plots(result, out)
    live_plots = write_live_plots(result, out)
    within_plots = write_within_plots(result, out)
    env = Environment(
        loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(default=True)
    )
    env.filters["fmt"] = _fmt
    env.filters["fmt_p"] = _fmt_p
    env.filters["num"] = _num
    html = env.get_template("report.html").render(
        data=data,
        names=NAMES,
        titles=TABLE_TITLES,
        metrics=METRICS,
        metrics_of=metrics_of,
        live_names=LIVE_NAMES,
        hyper_counts=hyper_counts(data["selections"]),
        hyper_folds=hyper_folds(data["selections"]),
        fits=fits(data),
        plots=_figures(plots, out),
        live_plots=_figures(live_plots, out),
        flags_seen=flags_seen(data),
        flag_help=FLAG_HELP,
        within_plots=within_plots,
    )
    html_path = out / "report.html"
    html_path.write_text(html)
    return {"json": json_path, "html": html_path, "plots": out / "plots"}
