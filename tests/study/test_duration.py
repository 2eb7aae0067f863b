"""The session-length estimate (issue 23 item 1): counts from simulated rollouts priced at the
documented rates, the consent's stated minutes against it, and `implied check-study`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main
from app.study import duration
from app.study.config import load_study_file

REPO = Path(__file__).resolve().parents[2]
SHIPPED = [REPO / "studies" / "study_a.toml", REPO / "studies" / "study_b.toml"]
TINY = REPO / "tests" / "system" / "studies" / "sys_a.toml"  # 1 episode a task, 2 steps a cap


@pytest.mark.parametrize(("text", "minutes"), [
    ("The study takes about 40 minutes.", 40.0),
    ("It takes 60–75 minutes in all.", 67.5),
    ("about 20 to 30 min, with a break", 25.0),
    ("No length is given here.", None),
])
def test_the_consents_stated_minutes_are_read(text, minutes):
    assert duration.consent_minutes(text) == minutes


def test_one_step_is_priced_by_hand():
    step = duration.StepCount(listed=3, robot_unchosen=4, human_unchosen=2)
    cfg, _, _ = load_study_file(TINY)  # labels, a required judgment, motion on
    action, feedback, judged = duration._step_seconds(step, cfg, duration.Rates(), 3.5)
    assert action == pytest.approx(1.0 + 3.0 + 0.5 * 3)
    assert feedback == pytest.approx(1.0 + 2.0 + 2.6 + 3.5 + 3.5 * 6)
    assert judged == 7
    optional = cfg.model_copy(update={"label_unchosen": False, "feedback_optional": True,
                                      "motion": False})
    _, feedback, judged = duration._step_seconds(step, optional, duration.Rates(), 3.5)
    assert feedback == pytest.approx(1.0 + 2.0 + 1.5) and judged == 0


def test_the_estimate_counts_the_study_files_own_steps_and_warns_on_the_consent():
    cfg, _, _ = load_study_file(TINY)
    est = duration.estimate(cfg, rollouts=2)
    assert 2 <= est.steps <= 2 * cfg.max_steps  # one episode a task, cut at the cap
    assert sum(est.parts.values()) == pytest.approx(est.minutes)
    assert est.low < est.minutes < est.high
    assert est.judgments > est.steps  # the robot's action plus its labels at every step
    warnings = duration.check(cfg, est)  # it states 40 minutes for a session of a few
    assert len(warnings) == 1 and "40 minutes" in warnings[0]
    stated = cfg.model_copy(update={"consent_text": f"About {est.minutes:.0f} minutes."})
    assert duration.check(stated, est) == []
    silent = cfg.model_copy(update={"consent_text": "Take part."})
    assert "states no duration" in duration.check(silent, est)[0]


def test_the_step_cap_and_episode_options_change_the_estimate():
    cfg, _, _ = load_study_file(TINY)
    longer = duration.with_options(cfg, max_steps=6)
    assert longer.max_steps == 6 and cfg.max_steps == 2
    assert duration.estimate(longer, rollouts=1).steps > duration.estimate(cfg, rollouts=1).steps


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_the_shipped_consent_texts_state_what_a_session_takes(path):
    cfg, _, _ = load_study_file(path)
    est = duration.estimate(cfg, rollouts=3)
    assert duration.check(cfg, est) == [], est.to_dict()


def test_check_study_prints_the_estimate_and_refuses_a_bad_file(capsys, tmp_path):
    assert main(["check-study", str(TINY), "--rollouts", "1", "--strict"]) == 1  # the warning
    out = capsys.readouterr().out
    assert "estimated session:" in out and "warning: the consent text says 40 minutes" in out
    assert main(["check-study", str(TINY), "--rollouts", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["consent_minutes"] == 40 and data["estimate"]["steps"] >= 2
    bad = tmp_path / "bad.toml"
    bad.write_text('id = "x"\n')
    assert main(["check-study", str(bad)]) == 1
    assert "not a usable study file" in capsys.readouterr().err
