"""A report a reviewer accepts (issue 21 item 9): flow, provenance, captions, Holm, diagnostics.

A recorded study with three participants, a bot, an excluded participant and a dropout,
evaluated through `implied evaluate` (the test study cannot screen out: a consent refusal is in
the flow's unit test).
"""

from __future__ import annotations

import json
import re
from html import unescape

import numpy as np
import pytest

from app.cli import main
from app.evaluation import flow
from tests.bots import Bot, continue_session, run_session, start
from tests.export.conftest import bot_study, wait_for_updates

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """report.json and report.html of the study above."""
    from app.db.admin_models import SessionExclusion
    from tests.admin.conftest import session_id_of
    from tests.bots import SessionRecord

    tmp = tmp_path_factory.mktemp("review")
    with bot_study(tmp, (1, 2, 3)) as (url, client, _):
        bot = Bot(np.random.default_rng(11))
        token, page = start(client, "test_a", label="bot:t0-0")  # `implied bots`' label
        continue_session(client, SessionRecord(token), page, bot)
        excluded = run_session(client, "test_a", Bot(np.random.default_rng(12)))
        dropout = run_session(client, "test_a", Bot(np.random.default_rng(13)),
                              stop_at="feedback")
        assert dropout.final["kind"] == "feedback"
        with client.app.state.sessionmaker() as db:
            db.add(SessionExclusion(session_id=session_id_of(client, excluded.token),
                                    reason="inattentive", excluded_by="alice"))
            db.commit()
        wait_for_updates(client)
    out = tmp / "report"
    assert main(["evaluate", "--study", "test_a", "--url", url, "--methods", "fixed,human",
                 "--out", str(out), "--variants", "both", "--taus", "0.5", "--n-jobs", "1",
                 "--quiet", "--set", "max_iteration=20"]) == 0
    return json.loads((out / "report.json").read_text()), (out / "report.html").read_text()


def test_the_flow_puts_every_session_in_one_box_per_condition(report):
    data, html = report
    f = data["cohort"]["flow"]
    total = f["total"]
    assert total == {"sessions": 6, "screened_out": 0, "not_completed": 1, "bots": 1,
                     "excluded": 1, "other": 0, "analysed": 3}
    for group, counts in f["groups"].items():
        assert counts["sessions"] == sum(counts[s] for s in flow.STAGES), group
    assert sum(c["analysed"] for c in f["groups"].values()) == 3
    assert "Participant flow" in html and flow.STAGE_TITLES["bots"] in html
    # the detail stays, folded away
    assert re.search(r"<details><summary>Every session left out, with why \(3\)</summary>", html)


def test_each_session_counts_in_the_first_box_that_applies():
    def s(i, status="completed", label=None, excluded=False, reason=None, conditions=("x",)):
        return {"session_id": i, "status": status, "participant_label": label,
                "excluded": excluded, "exclusion_reason": reason, "conditions": conditions}

    sessions = [s(1, "screened_out", conditions=None), s(2, "abandoned", label="bot:r-0"),
                s(3, label="bot:r-1", excluded=True, reason="bot"), s(4, excluded=True,
                reason="inattentive"), s(5), s(6), s(7, conditions=("a", "b", "a"))]
    f = flow.flow(sessions, analysed={5, 7})
    assert f["groups"][flow.NOT_ASSIGNED] == {"sessions": 1, "screened_out": 1,
                                              "not_completed": 0, "bots": 0, "excluded": 0,
                                              "other": 0, "analysed": 0}
    assert f["groups"]["x"] == {"sessions": 5, "screened_out": 0, "not_completed": 1,
                                "bots": 1, "excluded": 1, "other": 1, "analysed": 1}
    assert f["groups"]["a → b"]["analysed"] == 1  # within subjects: the condition order
    assert list(f["groups"])[-1] == flow.NOT_ASSIGNED
    kept = flow.flow(sessions, analysed={3, 4, 5, 7}, include_excluded=True)["total"]
    assert (kept["bots"], kept["excluded"], kept["analysed"]) == (0, 0, 4)


def test_provenance_names_code_data_snapshot_and_command(report):
    data, html = report
    prov = data["provenance"]
    assert prov["code_version"].startswith(("git ", "implied-study "))
    assert prov["command"].startswith("implied evaluate --study test_a --url sqlite:")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", prov["snapshot_at"])
    assert "study 'test_a'" in prov["source"] and len(prov["learner_config_hash"]) == 64
    versions = data["cohort"]["versions"]
    assert versions and all(v["content_hash"][:16] in html for v in versions)
    assert prov["code_version"] in html and prov["snapshot_at"] in html


def test_figures_have_captions_not_file_names(report):
    _, html = report
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", html, re.S)
    sources = re.findall(r'<img src="([^"]+)"', html)
    assert captions and sources
    names = {s for src in sources for s in (src, src.rsplit("/", 1)[-1])}
    for caption in captions:
        assert caption.strip() not in names and not caption.strip().endswith(".svg")
        assert len(caption) > 80, caption


def test_p_values_come_with_holm_and_the_diagnostics_are_explained(report):
    from app.evaluation.report import FLAG_HELP
    from app.evaluation.stats import holm

    data, html = report
    assert data["multiplicity"]["method"] == "holm"
    tests = [test for table in data["tables"].values() for t in table.values()
             for tests in t["tests"].values() for test in tests.values()]
    raw = [t["p"] for t in tests]
    assert [t["p_holm"] for t in tests] == holm(raw)
    assert all(h is None or h >= p for h, p in zip(holm(raw), raw, strict=True))
    assert "Holm-adjusted" in html and "p (Holm)" in html
    flagged = {f for t in tests for f in t["flags"]}
    for flag in flagged & set(FLAG_HELP):
        assert FLAG_HELP[flag] in unescape(html)


def test_holm_adjusts_a_known_family():
    from app.evaluation.stats import holm

    # R: p.adjust(c(0.01, 0.04, 0.03, 0.5), "holm") = 0.04 0.09 0.09 0.5 (None: not in it)
    got = holm([0.01, 0.04, 0.03, None, 0.5])
    assert got[3] is None
    assert np.allclose([got[i] for i in (0, 1, 2, 4)], [0.04, 0.09, 0.09, 0.5])
