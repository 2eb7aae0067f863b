"""`implied evaluate` counts completed, non-excluded sessions only, and says who it left out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from tests.bots import Bot, run_session, submit
from tests.export.conftest import bot_study, wait_for_updates


@pytest.fixture(scope="module")
def study_with_dropout(tmp_path_factory):
    """Three finished bot sessions and one abandoned after its first labelled step."""
    with bot_study(tmp_path_factory.mktemp("dropout"), (1, 2, 3)) as (url, client, _):
        bot = Bot(np.random.default_rng(9))
        record = run_session(client, "test_a", bot, stop_at="feedback")
        page = record.final
        response = submit(client, record.token, page, bot.answer(page))
        assert response.status_code == 200
        wait_for_updates(client)
    return url


def _evaluate(url: str, out, *extra: str) -> dict:
    args = ["evaluate", "--study", "test_a", "--url", url, "--methods", "fixed,human",
            "--out", str(out), "--variants", "both", "--taus", "0.5", "--n-jobs", "1",
            "--quiet", "--set", "max_iteration=20", *extra]
    assert main(args) == 0
    return json.loads((out / "report.json").read_text())


def test_an_abandoned_session_is_left_out_by_default_and_reported(study_with_dropout, tmp_path,
                                                                  capsys):
    data = _evaluate(study_with_dropout, tmp_path / "default")
    cohort = data["cohort"]
    assert cohort["participants"] == {"sandwich": 3, "block_sorting": 3}
    assert [r["session_id"] for r in cohort["left_out"]] == [4]
    assert cohort["left_out"][0]["reason"].startswith("not completed (status active")
    assert "left out" in capsys.readouterr().err
    html = (tmp_path / "default" / "report.html").read_text()
    assert "Left out" in html and "not completed" in html
    assert min(data["eval_steps"].values()) > 0  # the dropout's single step does not pin it


def test_include_incomplete_evaluates_it_too(study_with_dropout, tmp_path):
    data = _evaluate(study_with_dropout, tmp_path / "all", "--include-incomplete")
    cohort = data["cohort"]
    assert sorted(cohort["participants"].values()) == [3, 4]  # its first task only
    assert cohort["left_out"] == [] and cohort["include_incomplete"] is True
    assert 0 in data["eval_steps"].values()  # one step recorded: the earliest completion is 0
