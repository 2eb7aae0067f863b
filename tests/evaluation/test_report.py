"""The whole offline evaluation on a tiny cohort: tables, τ table, plots, JSON and HTML."""

from __future__ import annotations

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
    run = evaluate(traces, methods=("fixed", "implied"), base=FAST, variants=("implicit",),
                   taus=(0.5,), progress=False)
    implied = run.curves_for("block_sorting", "implicit", "implied")
    fixed = run.curves_for("block_sorting", "implicit", "fixed")
    assert all(c.labels for c in implied)
    for c in implied + fixed:  # scored on the human's sets only
        assert all(lab == {} for lab in c.labels[0::2])  # robot sets come first at each step
    assert any(a.labels != b.labels for a, b in zip(implied, fixed, strict=True))
