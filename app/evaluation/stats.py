"""Summary statistics of the evaluation: mean ± standard error and linear mixed-effects tests."""

from __future__ import annotations

import warnings

import numpy as np

from app.learning import metrics

# statsmodels' warnings, named as a reader looks for them (message fragment -> flag).
FLAGS = (
    ("converge", "failed to converge"),
    ("boundary", "MLE on boundary"),
    ("singular", "singular"),
    ("positive definite", "Hessian not positive definite"),
)


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error over participants, ignoring None/nan (the learner's metric)."""
    return metrics.mean_se([float("nan") if v is None else float(v) for v in values])


def _flags(messages: list[str]) -> list[str]:
    return sorted({flag for m in messages for part, flag in FLAGS if part in m.lower()})


def mixedlm_fit(endog: np.ndarray, exog: np.ndarray, names: list[str], groups: np.ndarray
                ) -> dict:
    """REML fit of endog ~ exog + (1 | group) (statsmodels MixedLM) with its diagnostics.

    Returns per term the coefficient, standard error and two-sided Wald p-value, the warnings
    statsmodels raised (``warnings``) named as ``flags`` ("failed to converge", "MLE on
    boundary", "singular", "Hessian not positive definite"), the number of observations and
    groups, and the random-intercept variance; a fit that cannot be estimated says why.
    """
    # deferred: loads pandas, pyarrow, statsmodels
    from statsmodels.regression.mixed_linear_model import MixedLM

    out: dict = {"n_obs": int(len(endog)), "n_groups": int(len(set(groups.tolist()))),
                 "terms": {}, "warnings": [], "flags": [], "converged": False,
                 "group_var": None, "error": None}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = MixedLM(endog, exog, groups=groups).fit(reml=True)
    except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. a constant metric
        out["error"] = f"not estimable: {exc}"
        return out
    messages = sorted({str(w.message).splitlines()[0] for w in caught})
    out.update(warnings=messages, flags=_flags(messages), converged=bool(fit.converged),
               group_var=_finite(np.asarray(fit.cov_re).ravel()[0]))
    if not fit.converged and "failed to converge" not in out["flags"]:
        out["flags"] = sorted([*out["flags"], "failed to converge"])
    for i, name in enumerate(names):
        out["terms"][name] = {"coef": _finite(fit.params[i]), "se": _finite(fit.bse[i]),
                              "p": _finite(fit.pvalues[i])}
    return out


def ols_fit(endog: np.ndarray, exog: np.ndarray, names: list[str]) -> dict:
    """Ordinary least squares with the same result layout as `mixedlm_fit` (no group term).

    For data with one observation per participant, where a random intercept is not identified.
    """
    # deferred: loads joblib, pandas, pyarrow, statsmodels
    import statsmodels.api as sm

    out: dict = {"n_obs": int(len(endog)), "n_groups": int(len(endog)), "terms": {},
                 "warnings": [], "flags": [], "converged": True, "group_var": None,
                 "error": None}
    try:
        fit = sm.OLS(endog, exog).fit()
    except (np.linalg.LinAlgError, ValueError) as exc:
        out["error"] = f"not estimable: {exc}"
        return out
    for i, name in enumerate(names):
        out["terms"][name] = {"coef": _finite(fit.params[i]), "se": _finite(fit.bse[i]),
                              "p": _finite(fit.pvalues[i])}
    return out


def _finite(x) -> float | None:  # noqa: ANN001
    x = float(x)
    return x if np.isfinite(x) else None


def mixedlm_vs_reference(
    values: dict[str, dict[str, float]], reference: str
) -> dict[str, dict[str, float | None | str]]:
    """Per method, the fixed effect of method vs `reference` with a participant random intercept.

    `values[method][participant]` is the metric at the evaluation step. The model is
    metric ~ 1 + C(method, Treatment(reference)) + (1 | participant), fit by REML (statsmodels
    MixedLM); per contrast: coefficient, SE, two-sided Wald p, and the fit's diagnostics
    (`note` joins the warnings; `flags` names them; `fit` has N and the group variance).
    """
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
    fit = mixedlm_fit(endog, exog, ["intercept", *others], groups)
    summary = {k: fit[k] for k in ("n_obs", "n_groups", "converged", "group_var")}
    for o in others:
        term = fit["terms"].get(o, {"coef": None, "se": None, "p": None})
        out[o] = {**term, "note": fit["error"] or "; ".join(fit["warnings"]),
                  "flags": fit["flags"] + (["not estimable"] if fit["error"] else []),
                  "fit": summary}
    return out


def holm(pvalues: list[float | None]) -> list[float | None]:
    """Holm-adjusted p-values (step-down, family-wise error) of one family; None stays None."""
    # deferred: loads pandas, pyarrow, statsmodels
    from statsmodels.stats.multitest import multipletests

    given = [i for i, p in enumerate(pvalues) if p is not None and np.isfinite(p)]
    out: list[float | None] = [None] * len(pvalues)
    if given:
        adjusted = multipletests([pvalues[i] for i in given], method="holm")[1]
        for i, p in zip(given, adjusted, strict=True):
            out[i] = float(p)
    return out
