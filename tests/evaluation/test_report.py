"""The whole offline evaluation on a tiny cohort: tables, τ table, plots, JSON and HTML."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from app.evaluation.report import write_report
from app.evaluation.run import evaluate
from app.learning.learner import LearnerConfig
from tests.evaluation.cohort import cohort

FAST = LearnerConfig(max_iteration=50)


@pytest.fixture(scope="module")
def result():
    traces = cohort(4, episodes=("1",), max_steps=4)
    return evaluate(
        traces, methods=("fixed", "implied", "human"), base=FAST,
        variants=("both", "explicit"), progress=False,
    )


def test_human_oracle_has_perfect_f1_and_fixed_does_not(result):
    human = result.curves_for("block_sorting", "both", "human")
    assert len(human) == 4 and all(np.allclose(c.f1, 1.0) for c in human)
    fixed = result.curves_for("block_sorting", "both", "fixed")
    assert any(np.nanmin(c.f1) < 1.0 for c in fixed)


def test_tables_have_every_method_and_metric_at_the_earliest_completion_step(result):
    table = result.tables["both"]["block_sorting"]
    assert table["step"] == 3
    assert set(table["rows"]) == {"fixed", "implied", "human"}
    for row in table["rows"].values():
        assert np.isfinite(row["l2"]["mean"]) and 0.0 <= row["conflict"]["mean"] <= 1.0
    assert set(table["tests"]["l2"]) == {"fixed", "human"}
    assert "fixed" in table["tests"]["f1"] and "human" not in table["tests"]["f1"]


def test_tau_table_and_selection_records(result):
    assert set(result.tau["block_sorting"]["rows"]) == {"0.25", "0.5", "0.75"}
    sel = [s for s in result.selections if s.method == "implied"]
    assert len(sel) == 4 * 2  # 4 held-out participants × 2 variants
    assert all(s.held_out not in s.train + s.validation for s in sel)


def test_inconsistency_is_a_rate(result):
    both = result.inconsistency["block_sorting"]["both"]
    assert 0.0 < both["label"]["mean"] <= 1.0 and 0.0 < both["timestep"]["mean"] <= 1.0


def test_report_files_are_written_and_not_empty(result, tmp_path):
    paths = write_report(result, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["eval_steps"] == {"block_sorting": 3}
    html = paths["html"].read_text()
    assert "Table 1" in html and "Table 4" in html and "IMPLIED" in html
    plots = sorted(p.name for p in paths["plots"].iterdir())
    assert "f1_block_sorting_both.png" in plots and "f1_block_sorting_both.svg" in plots
    for p in paths["plots"].iterdir():
        assert p.stat().st_size > 1000
    assert paths["plots"].joinpath("f1_block_sorting_both.png").read_bytes()[:4] == b"\x89PNG"


def test_implicit_only_implied_is_relabelled_from_all_direct_evidence():
    """Implicit-only IMPLIED is not the fixed rule: the robot's evidence trains its classifier.

    (Were the traces filtered to the human's sets, every direct label would be "accepted",
    P_learned undefined and IMPLIED identical to Fixed-Rule.)
    """
    traces = cohort(4, episodes=("1",), max_steps=6)
    # latent λ: on 6 steps the default Bernoulli λ = 4(μ − ½)² keeps every fixed-rule label
    latent = dataclasses.replace(FAST, gp_variance="latent")
    run = evaluate(traces, methods=("fixed", "implied"), base=latent, variants=("implicit",),
                   taus=(0.5,), progress=False)
    implied = run.curves_for("block_sorting", "implicit", "implied")
    fixed = run.curves_for("block_sorting", "implicit", "fixed")
    assert all(c.labels for c in implied)
    for c in implied + fixed:  # scored on the human's sets only
        assert all(lab == {} for lab in c.labels[0::2])  # robot sets come first at each step
    assert any(a.labels != b.labels for a, b in zip(implied, fixed, strict=True))


def test_report_names_skipped_methods_n_per_table_and_lme_diagnostics(result, tmp_path):
    from app.evaluation.report import _num

    html = write_report(result, tmp_path)["html"].read_text()
    assert result.skipped["llm_hb"] == "not requested (--methods)"
    assert "<tr><td>LLM-HB</td><td class=\"text\">not requested (--methods)</td></tr>" in html
    table = result.tables["both"]["block_sorting"]
    assert table["n"] == 4 and table["participants"] == ["p0", "p1", "p2", "p3"]
    assert "block_sorting (step 4, N = 4 participants)" in html
    for metric, tests in table["tests"].items():
        for method, test in tests.items():
            assert {"coef", "se", "p", "flags", "fit"} <= set(test), (metric, method)
            assert test["fit"]["n_groups"] == 4
            assert f"<td>{_num(test['coef'])}</td><td>{_num(test['se'])}</td>" in html
            for flag in test["flags"]:  # each warning statsmodels raised is in the HTML
                assert flag in html


def test_mixedlm_names_boundary_and_convergence_warnings():
    from app.evaluation.stats import mixedlm_fit

    rng = np.random.default_rng(0)
    x = np.r_[np.zeros(6), np.ones(6)]  # one observation per participant: not identified
    fit = mixedlm_fit(1.0 - 0.3 * x + rng.normal(0, 0.1, 12), np.column_stack([np.ones(12), x]),
                      ["intercept", "x"], np.arange(12).astype(str))
    assert "MLE on boundary" in fit["flags"] and fit["warnings"]
    assert fit["terms"]["x"]["coef"] == pytest.approx(-0.3, abs=0.15)
    flat = mixedlm_fit(np.ones(8), np.column_stack([np.ones(8), np.r_[np.zeros(4), np.ones(4)]]),
                       ["intercept", "x"], np.repeat(np.arange(4), 2).astype(str))
    assert flat["error"] or flat["flags"]  # a constant metric is never reported as a clean fit


def test_hyperparameters_are_a_compact_table_not_dict_text(result, tmp_path):
    from app.evaluation.report import hyper_counts, theta

    html = write_report(result, tmp_path)["html"].read_text()
    assert "{&#39;signal_variance&#39;" not in html and "signal_variance" not in html
    counts = hyper_counts([s.to_dict() for s in result.selections])
    assert len(counts) == 2  # block_sorting x {both, explicit} x IMPLIED
    assert all(h["folds"] == 4 == sum(n for _, n in h["chosen"]) for h in counts)
    for s in result.selections:
        assert theta(s.chosen) in html
    assert theta({"signal_variance": 1.0, "bias_variance": 0.2}) == "σ_b²=0.2, σ_l²=1"


def _live_cohort():
    """Four block-sorting traces with stored beliefs, two per condition."""
    from dataclasses import replace

    rng = np.random.default_rng(5)
    out = []
    for i, t in enumerate(cohort(4, episodes=("1",), max_steps=4)):
        estimates = {n: list(rng.normal(size=t.w_true.shape)) for n in range(t.n_steps)}
        implication = ("fixed", "human")[i % 2]
        out.append(replace(t, condition=implication, live={
            "estimates": estimates, "implication": implication, "config": {"gamma": 5.0}}))
    return out


def test_section3_uses_the_stored_beliefs_per_condition():
    from app.evaluation import live
    from app.learning.metrics import l2_error

    traces = _live_cohort()
    steps = live.eval_steps(traces)
    assert steps == {"block_sorting": 3}
    summary = live.summarise([live.trace_curves(t, 3, 5.0) for t in traces])
    task = summary["tasks"]["block_sorting"]
    assert task["conflict_steps"] == [0, 1, 2, 3]
    for name, cond in task["conditions"].items():
        mine = [t for t in traces if t.condition == name]
        assert cond["n"] == 2 and cond["participants"] == [t.participant for t in mine]
        direct = [l2_error(np.asarray(t.live["estimates"][3]), t.w_true) for t in mine]
        assert cond["at_eval"]["l2"]["mean"] == pytest.approx(np.mean(direct))
        assert 0.0 <= cond["at_eval"]["conflict"]["mean"] <= 1.0
    test = summary["tests"]["l2"]
    assert test["model"].startswith("l2 ~ 0 + task + task:condition, OLS")  # one task
    (contrast,) = test["contrasts"].values()
    fixed, human = (task["conditions"][c]["at_eval"]["l2"]["mean"] for c in ("fixed", "human"))
    assert contrast["coef"] == pytest.approx(human - fixed, abs=1e-6)
    assert test["fit"]["n_obs"] == test["fit"]["n_groups"] == 4
