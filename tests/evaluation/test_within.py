"""Section 5.2's within-subjects analysis: each participant under both conditions, the order as a
covariate and a participant random intercept; the metrics checked by hand on small cases."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from app.evaluation import live, within
from app.learning.evidence import Options
from tests.evaluation.cohort import cohort


def test_rational_rate_counts_argmax_robot_actions_of_the_combined_reward():
    from app.evaluation.traces import Trace

    w = np.array([1.0, 0.0])
    phi = np.array([[0.0, 0.0], [1.0, 0.0]])  # the second action is preferred by w
    robot = [Options(0, "robot", "explicit", ("a", "b"), np.array([1.0, 0.0]), phi, c, None)
             for c in (0, 1, 1)]
    human = Options(0, "human", "implicit", ("x",), np.zeros(1), np.zeros((1, 2)), 0, True)
    trace = Trace("p", "pizza", w, (robot[0], human, robot[1], robot[2]), (0, 0, 1, 2))
    # γ = 5: R = [1, 5] → "b" is rational; γ = 0.1: R = [1, 0.1] → "a" is
    assert within.rational_rate(trace, 2, 5.0) == pytest.approx(2 / 3)
    assert within.rational_rate(trace, 2, 0.1) == pytest.approx(1 / 3)
    assert within.rational_rate(trace, 0, 5.0) == 0.0
    assert within.explicit_count(trace) == 0


def _within_cohort(people: int = 6):
    """Each person twice (blocks 1 and 2, order counterbalanced); IMPLIED's beliefs near w_true."""
    rng = np.random.default_rng(3)
    out = []
    for i, t in enumerate(cohort(people, episodes=("1", "2"), max_steps=3)):  # two trials
        first = ("implied", "fixed")[i % 2]
        for block, condition in ((1, first), (2, "fixed" if first == "implied" else "implied")):
            noise = 0.05 if condition == "implied" else 1.0
            estimates = {n: list(t.w_true + rng.normal(scale=noise, size=t.w_true.shape))
                         for n in range(t.n_steps)}
            out.append(replace(t, participant=f"{t.participant}/b{block}", condition=condition,
                               live={"estimates": estimates, "implication": condition,
                                     "config": {"gamma": 5.0}, "block_index": block}))
    return out


def test_the_within_test_sees_each_person_under_both_conditions(tmp_path):
    from app.learning.metrics import l2_error

    traces = _within_cohort()
    step = live.eval_steps(traces)["block_sorting"]
    curves = [{"participant": t.participant, "task": t.task, "condition": t.condition,
               "implication": t.condition, "eval_step": step, "l2": live.l2_curve(t),
               "conflict": live.conflict_curve(t, [step], 5.0)} for t in traces]  # (cheap)
    summary = within.summarise(traces, curves, 5.0)
    task = summary["tasks"]["block_sorting"]
    assert task["n"] == 6 and task["without_every_condition"] == [] and task["eval_step"] == step
    assert task["reference"] == "fixed"
    assert sorted({r["order"] for r in task["rows"]}) == [0, 1]
    by = {(r["participant"], r["condition"]): r for r in task["rows"]}
    assert len(by) == 12
    for (person, condition), r in by.items():  # the L2 of the stored belief at the eval step
        t = next(t for t in traces if t.participant.startswith(person + "/")
                 and t.condition == condition)
        assert r["l2"] == pytest.approx(l2_error(np.asarray(t.live["estimates"][step]),
                                                 t.w_true))
        assert 0.0 <= r["conflict"] <= 1.0 and 0.0 <= r["rational"] <= 1.0
        assert r["steps"] == t.n_steps and r["explicit"] == within.explicit_count(t)
    fit = task["tests"]["l2"]["fit"]
    assert fit["n_obs"] == 12 and fit["n_groups"] == 6
    effect = fit["terms"]["implied vs fixed"]
    means = task["conditions"]
    assert effect["coef"] == pytest.approx(means["implied"]["l2"]["mean"] -
                                           means["fixed"]["l2"]["mean"], abs=0.05)
    assert effect["coef"] < 0 and effect["p"] < 0.05
    assert "second in order" in fit["terms"]
    _per_trial(traces, curves, task)
    _report_shows(summary, tmp_path)


def _per_trial(traces, curves, task: dict) -> None:
    """Trials are the episodes; each trial's L2 at its own earliest completion step, by hand."""
    from app.learning.metrics import l2_error

    spans = {t.participant: within.trial_spans(t) for t in traces}
    assert all(len(s) == 2 and s[0][0] == 0 and s[1][0] == s[0][1] + 1 for s in spans.values())
    for condition in ("implied", "fixed"):
        cells = task["trials"][condition]
        assert list(cells) == ["1", "2"]
        for k, cell in cells.items():
            assert cell["l2"]["n"] == 6 and cell["rational"]["n"] <= 6
            local = min(s[int(k) - 1][1] - s[int(k) - 1][0] for s in spans.values())
            assert cell["eval_step"] == local
            ts = [t for t in traces if t.condition == condition]
            hand = [l2_error(np.asarray(t.live["estimates"][spans[t.participant][int(k) - 1][0]
                                                            + local]), t.w_true) for t in ts]
            assert cell["l2"]["mean"] == pytest.approx(np.mean(hand))
            assert 0.0 <= cell["rational"]["mean"] <= 1.0
    assert task["trials"]["implied"]["2"]["l2"]["mean"] < task["trials"]["fixed"]["2"]["l2"]["mean"]


def _report_shows(summary: dict, out) -> None:
    from app.evaluation.report import write_report
    from app.evaluation.run import Evaluation

    html = write_report(Evaluation(methods=(), eval_steps={}, within=summary), out)["html"]
    text = html.read_text()
    assert "Section 5.2: within subjects" in text and "implied vs fixed" in text
    assert "second in order" in text and "N = 6" in text
    assert "Per trial" in text and "pizza 1 and" in text
    assert "within_trials_block_sorting.svg" in text
    svg = out / "plots" / "within_trials_block_sorting.svg"
    assert svg.read_text().lstrip().startswith("<?xml") and "trial 2" in svg.read_text()
    report = json.loads((out / "report.json").read_text())
    assert report["within"]["tasks"]["block_sorting"]["trials"]["fixed"]["1"]["l2"]["n"] == 6


def test_a_between_subjects_cohort_has_no_within_section():
    traces = [replace(t, live={"estimates": {0: list(t.w_true)}, "implication": "fixed",
                               "block_index": 0}) for t in cohort(3, episodes=("1",),
                                                                   max_steps=2)]
    curves = [{"participant": t.participant, "task": t.task, "condition": "fixed",
               "implication": "fixed", "eval_step": 0, "l2": live.l2_curve(t),
               "conflict": np.array([0.0])} for t in traces]
    assert within.summarise(traces, curves, 5.0) == {}
