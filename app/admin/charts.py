"""Server-side SVG line charts for the session page (matplotlib, no JavaScript)."""

from __future__ import annotations

import io

import numpy as np

from app.evaluation.plots import COLOURS, NAMES


def _pyplot():
    """pyplot on the headless Agg backend (imported late: only chart requests need it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _svg(fig) -> bytes:
    """The figure as SVG bytes; the figure is closed (the server draws many)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="svg")
    plt.close(fig)
    return buffer.getvalue()


def line_chart(series: dict[str, tuple[list[float], list[float]]], title: str, ylabel: str,
               ylim: tuple[float, float] | None = None) -> bytes:
    """SVG bytes of one chart: `series[name] = (x, y)`."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 2.8), dpi=100)
    for name, (x, y) in series.items():
        ax.plot(x, y, label=NAMES.get(name, name), color=COLOURS.get(name), lw=1.5, marker=".")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("block step")
    ax.set_ylabel(ylabel)
    if ylim:
        ax.set_ylim(*ylim)
    if series:
        ax.legend(fontsize=7, frameon=False, ncol=2)
    else:
        ax.text(0.5, 0.5, "no data yet", ha="center", va="center", transform=ax.transAxes)
    return _svg(fig)


def belief_chart(n: list[int], estimates: list[list[float]], names: tuple[str, ...],
                 w_true: list[float] | None, title: str) -> bytes:
    """Every component of ŵ over the block's updates; dotted lines at the true weights."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.0), dpi=100)
    est = np.asarray(estimates, float).reshape(len(n), -1) if n else np.zeros((0, 0))
    cmap = plt.get_cmap("tab10")
    for j in range(est.shape[1]):
        label = names[j] if j < len(names) else f"w{j}"
        ax.plot(n, est[:, j], color=cmap(j % 10), lw=1.2, label=label)
        if w_true is not None and j < len(w_true):
            ax.axhline(w_true[j], color=cmap(j % 10), lw=0.8, ls=":")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("block step")
    ax.set_ylabel("ŵ component")
    if est.size:
        ax.legend(fontsize=6, frameon=False, ncol=3)
    else:
        ax.text(0.5, 0.5, "no update yet", ha="center", va="center", transform=ax.transAxes)
    return _svg(fig)
