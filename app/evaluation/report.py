"""Write an Evaluation as report/: report.json, report.html and F1/L2 plots (PNG + SVG)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from jinja2 import Environment, FileSystemLoader, select_autoescape

from app.evaluation.methods import NAMES
from app.evaluation.plots import metric_over_time
from app.evaluation.run import Evaluation

TEMPLATES = Path(__file__).parent / "templates"
TABLE_TITLES = {
    "both": "Table 1: explicit and implicit feedback",
    "explicit": "Table 2: explicit feedback only",
    "implicit": "Table 3: implicit feedback only",
}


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


def write_plots(result: Evaluation, out: Path) -> list[Path]:
    """F1 over time per method (Figure 3 style; Human excluded) and L2 over time, per variant."""
    paths = []
    variants = sorted({c.variant for c in result.curves if not c.variant.startswith("tau")})
    for task, step in result.eval_steps.items():
        for variant in variants:
            for metric, label in (("f1", "F1 (unchosen actions)"), ("l2", "L2 error")):
                series = {
                    m: [getattr(c, metric) for c in result.curves_for(task, variant, m)]
                    for m in result.methods
                    if not (metric == "f1" and m == "human")
                }
                series = {m: rows for m, rows in series.items() if rows}
                if not series:
                    continue
                paths += metric_over_time(
                    series, step, f"{task} ({variant})", label,
                    out / "plots" / f"{metric}_{task}_{variant}",
                )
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
    return f"{test['p']:.3g}"


def write_report(result: Evaluation, out: Path) -> dict[str, Path]:
    """Write report.json, plots and report.html into `out`; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    data = _clean(result.to_dict())
    json_path = out / "report.json"
    json_path.write_text(json.dumps(data, indent=1))
    plots = write_plots(result, out)
    env = Environment(
        loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(default=True)
    )
    env.filters["fmt"] = _fmt
    env.filters["fmt_p"] = _fmt_p
    html = env.get_template("report.html").render(
        data=data,
        names=NAMES,
        titles=TABLE_TITLES,
        plots=[p.relative_to(out).as_posix() for p in plots if p.suffix == ".svg"],
    )
    html_path = out / "report.html"
    html_path.write_text(html)
    return {"json": json_path, "html": html_path, "plots": out / "plots"}
