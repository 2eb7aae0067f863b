"""The dashboard's "Session length" card (issue 23): the estimate, the consent's stated minutes
with the 25 % warning, and the measured median / p90 per page kind of completed sessions."""

from __future__ import annotations

from datetime import datetime, timedelta

from app.study.page_times import per_kind_seconds
from tests.admin.conftest import login, run_bot

T0 = datetime(2026, 12, 23, 12, 0, 0)


def at(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


def test_time_on_a_page_runs_from_the_previous_submission_by_hand():
    submits = [("consent", at(10)), ("demographics", at(40)), ("action", at(45)),
               ("feedback", at(60)), ("feedback", at(80)), ("action", at(62))]  # any order
    assert per_kind_seconds(T0, submits) == {"consent": 10.0, "demographics": 30.0,
                                             "action": 5.0 + 2.0, "feedback": 15.0 + 18.0}


def test_the_study_page_shows_estimate_warning_and_measured_times(client):
    login(client)
    before = client.get("/admin/studies/test_a").text
    assert 'id="session-length"' in before and "No completed session yet." in before
    assert "The consent text states 40 minutes" in before
    # the short test study says 40 minutes and takes a few
    assert "Warning: the consent text says 40 minutes but the estimate is" in before
    run_bot(client)
    after = client.get("/admin/studies/test_a").text
    assert "Completed sessions (1): median" in after
    row = after.split("<tr><td>feedback</td>", 1)[1].split("</tr>", 1)[0]
    assert row.count("<td>") == 3 and "–" not in row  # estimate, measured median and p90
