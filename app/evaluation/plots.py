"""Figure 3 style plots: F1 over time per method (mean ± SE), earliest completion step dashed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.evaluation.methods import NAMES

# Paper colours (\examplesymbol in the tables).
COLOURS = {
    "implied": "#FF7F0E",
    "fixed": "#449D7B",
    "no_prior": "#7570B3",
    "implied_knn": "#8C564B",
    "llm": "#07BEE1",
    "llm_h": "#E7298A",
    "llm_b": "#12505B",
    "llm_hb": "#A4333D",
    "human": "#1F77B4",
}


def _mean_se(rows: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-step mean and SE over participants that reached the step (ragged rows)."""
    mat = np.full((len(rows), n), np.nan)
    for i, r in enumerate(rows):
        mat[i, : len(r)] = r[:n]
    count = np.sum(np.isfinite(mat), axis=0)
    mean = np.full(n, np.nan)
    se = np.zeros(n)
    ok = count > 0
    mean[ok] = np.nanmean(mat[:, ok], axis=0)
    many = count > 1
    se[many] = np.nanstd(mat[:, many], axis=0, ddof=1) / np.sqrt(count[many])
    return mean, se


def metric_over_time(
    series: dict[str, list[np.ndarray]],
    eval_step: int,
    title: str,
    ylabel: str,
    out_stem: Path,
    steps: list[int] | None = None,
    names: dict[str, str] | None = None,
) -> list[Path]:
    """Plot `series[method]` (one array per participant) to `out_stem`.png and .svg.

    `steps` are the 0-based timesteps of the array entries (default 0, 1, ...); `names`
    overrides the legend's method names.
    """
    # deferred: loads PIL, matplotlib
    import matplotlib

    matplotlib.use("Agg")
    # deferred: loads PIL, matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    n = max((len(r) for rows in series.values() for r in rows), default=0)
    fig, ax = plt.subplots(figsize=(4.2, 3.2), dpi=120)
    x = np.arange(1, n + 1) if steps is None else np.asarray(steps[:n]) + 1
    for method, rows in series.items():
        mean, se = _mean_se(rows, n)
        colour = COLOURS.get(method)
        label = (names or {}).get(method) or NAMES.get(method, method)
        ax.plot(x, mean, label=label, color=colour, lw=1.6, marker="o" if steps else None,
                ms=3)
        ax.fill_between(x, mean - se, mean + se, color=colour, alpha=0.2, lw=0)
    ax.axvline(eval_step + 1, ls="--", color="k", lw=1, label="earliest completion")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("timestep")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    return _save(fig, out_stem)


def per_trial(trials: dict[str, dict], names: dict[str, str], title: str, out_stem: Path
              ) -> list[Path]:
    """Section 5.2 per trial: live L2 error and the rational rate at each trial's earliest
    completion step, per condition (bars: mean ± SE over participants; N under each bar)."""
    # deferred: loads PIL, matplotlib
    import matplotlib

    matplotlib.use("Agg")
    # deferred: loads PIL, matplotlib
    import matplotlib.pyplot as plt

    conditions = list(trials)
    numbers = sorted({int(k) for t in trials.values() for k in t})
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.0), dpi=120)
    width = 0.8 / max(len(conditions), 1)
    for ax, metric, label in ((axes[0], "l2", "L2 error (live belief) ↓"),
                              (axes[1], "rational", "rational robot actions ↑")):
        for i, condition in enumerate(conditions):
            cells = [trials[condition].get(str(k)) or {} for k in numbers]
            mean = [np.nan if (c.get(metric) or {}).get("mean") is None
                    else c[metric]["mean"] for c in cells]
            se = [0.0 if not np.isfinite((c.get(metric) or {}).get("se") or np.nan)
                  else c[metric]["se"] for c in cells]
            x = np.arange(len(numbers)) + (i - (len(conditions) - 1) / 2) * width
            implication = next((c.get("implication") for c in cells if c), condition)
            ax.bar(x, mean, width, yerr=se, capsize=3, label=names.get(condition, condition),
                   color=COLOURS.get(implication or ""), alpha=0.85)
            for xi, c in zip(x, cells, strict=True):
                n = (c.get(metric) or {}).get("n", 0)
                ax.annotate(f"N={n}", (xi, 0), xytext=(0, 2), textcoords="offset points",
                            ha="center", va="bottom", fontsize=6)
        ax.set_xticks(np.arange(len(numbers)), [f"trial {k}" for k in numbers])
        ax.set_ylabel(label)
    axes[1].set_ylim(0, 1.05)
    axes[0].legend(fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out_stem)


def _save(fig, out_stem: Path) -> list[Path]:
    """Write the figure as PNG (the HTML report) and SVG (papers), then free it."""
    # deferred: loads PIL, matplotlib
    import matplotlib.pyplot as plt

    out_stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        path = out_stem.with_suffix(f".{ext}")
        fig.savefig(path)
        paths.append(path)
    plt.close(fig)
    return paths
