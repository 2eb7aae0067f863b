"""Summary statistics of the evaluation: mean ± standard error and linear mixed-effects tests."""

from __future__ import annotations

import warnings

import numpy as np

from app.learning import metrics


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error over participants, ignoring None/nan (the learner's metric)."""
    return metrics.mean_se([float("nan") if v is None else float(v) for v in values])


def mixedlm_vs_reference(
    values: dict[str, dict[str, float]], reference: str
) -> dict[str, dict[str, float | None | str]]:
    """Per method, the fixed effect of method vs `reference` with a participant random intercept.

    `values[method][participant]` is the metric at the evaluation step. The model is
    metric ~ 1 + C(method, Treatment(reference)) + (1 | participant), fit by REML (statsmodels
    MixedLM); the result holds each contrast's coefficient and two-sided Wald p-value.
    """
    from statsmodels.regression.mixed_linear_model import MixedLM

    methods = [reference] + sorted(m for m in values if m != reference)
    rows = [
        (m, p, v)
        for m in methods
        for p, v in values.get(m, {}).items()
        if v is not None and np.isfinite(v)
    ]
    others = methods[1:]
    out: dict[str, dict[str, float | None | str]] = {}
    if not others or reference not in values:
        return out
    endog = np.array([v for _, _, v in rows])
    exog = np.column_stack(
        [np.ones(len(rows))] + [[1.0 if m == o else 0.0 for m, _, _ in rows] for o in others]
    )
    groups = np.array([p for _, p, _ in rows])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = MixedLM(endog, exog, groups=groups).fit(reml=True)
        note = "; ".join(sorted({str(w.message).splitlines()[0] for w in caught}))
        for i, o in enumerate(others, start=1):
            p = float(fit.pvalues[i])
            out[o] = {
                "coef": float(fit.params[i]),
                "p": p if np.isfinite(p) else None,
                "note": note,
            }
    except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. constant metric
        for o in others:
            out[o] = {"coef": None, "p": None, "note": f"not estimable: {exc}"}
    return out
