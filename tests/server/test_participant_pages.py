"""Issue 11 on the real flow: task panel content, round/task summaries, the quiz, forced Wait,
session progress, and no internal key in any page's visible text (JSON API and HTML pages)."""

from __future__ import annotations

import html as html_lib
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from app.db import models as m
from app.domains import get_domain
from app.main import create_app
from tests.bots import Bot, continue_session, run_session, start, submit
from tests.conftest import SERVER_STUDIES, make_settings
from tests.participant_words import internal_words

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient


def kinds_of(record) -> list[str]:
    return [s.kind for s in record.submissions]


def test_round_and_task_summaries_sit_between_rounds_and_survive_reloads(app_client):
    bot = Bot(np.random.default_rng(11))
    record = run_session(app_client, "test_a", bot, stop_at="round_done")
    page = record.final
    assert page["kind"] == "round_done"
    summary = page["context"]["round"]
    assert summary["number"] == 1 and summary["steps"] == 4 and summary["cut_off"]  # cap 4
    assert summary["made"].startswith(("The sandwich has:", "Red bin:"))
    again = app_client.get(f"/api/v1/sessions/{record.token}").json()  # reload: same page
    assert (again["kind"], again["position"]) == ("round_done", page["position"])
    stale = record.submissions[-1]  # the last feedback, replayed from an old tab
    replay = submit(app_client, record.token, {"position": stale.position, "kind": stale.kind},
                    stale.payload)
    assert replay.status_code == 409 and replay.json()["page"]["kind"] == "round_done"
    html = app_client.get(f"/s/{record.token}").text
    assert "Round 1 done" in html and "step limit of 4" in html
    record = continue_session(app_client, record, page, bot)
    kinds = kinds_of(record)
    assert kinds.count("round_done") == 2 and kinds.count("task_done") == 2  # 2 tasks x 2 rounds
    for i, kind in enumerate(kinds):
        if kind in ("round_done", "task_done"):
            assert kinds[i - 1] == "feedback"
            assert kinds[i + 1] in ("action", "post_study", "preference")
    with app_client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == record.token)).one()
        ends = db.scalars(select(m.Event.kind).where(
            m.Event.session_id == sess.id, m.Event.kind.in_(("round_done", "task_done")))
            .order_by(m.Event.id)).all()
    assert ends == ["round_done", "task_done", "round_done", "task_done"]


def test_session_progress_never_goes_back(app_client):
    for study in ("test_a", "test_b"):
        record = run_session(app_client, study, Bot(np.random.default_rng(2)))
        values = [s.context["progress"]["percent"] for s in record.submissions]
        values.append(record.final["context"]["progress"]["percent"])
        assert values == sorted(values), study
        assert values[0] == 0 and values[-1] == 100


def test_the_quiz_explains_a_wrong_answer_and_asks_again(app_client):
    record = run_session(app_client, "test_a", Bot(np.random.default_rng(1)), stop_at="quiz")
    page, token = record.final, record.token
    ctx = page["context"]
    assert ctx["explanation"] is None and ctx["number"] == 1 and ctx["count"] == 1
    assert "correct" not in ctx  # the right answer is never sent to the browser
    wrong, right = ctx["choices"]
    html = app_client.get(f"/s/{token}").text
    assert ctx["question"] in html and "Read the instructions again" in html
    answered = submit(app_client, token, page, {"answer": wrong}).json()
    assert answered["kind"] == "quiz" and answered["position"] == page["position"] + 1
    assert answered["context"]["wrong_answer"] == wrong
    assert "preference you chose" in answered["context"]["explanation"]
    html = app_client.get(f"/s/{token}").text
    assert 'id="quiz-explanation"' in html and "Not quite" in html
    assert submit(app_client, token, page, {"answer": right}).status_code == 409  # stale
    bad = submit(app_client, token, answered, {"answer": "something else"})
    assert bad.status_code == 422 and "unknown answer" in bad.json()["detail"]
    after = submit(app_client, token, answered, {"answer": right}).json()
    assert after["kind"] == "preference"
    with app_client.app.state.sessionmaker() as db:
        sess = db.scalars(select(m.StudySession).where(m.StudySession.token == token)).one()
        rows = db.scalars(select(m.Event.data).where(
            m.Event.session_id == sess.id, m.Event.kind == "quiz").order_by(m.Event.id)).all()
    assert [(r["answer"], r["correct"], r["item"]) for r in rows] == [(wrong, False, 0),
                                                                      (right, True, 0)]


def test_a_wrong_quiz_answer_in_the_html_form_shows_the_explanation(app_client):
    record = run_session(app_client, "test_a", Bot(np.random.default_rng(4)), stop_at="quiz")
    page = record.final
    form = {"position": str(page["position"]), "kind": "quiz",
            "answer": page["context"]["choices"][0]}
    response = app_client.post(f"/s/{record.token}", data=form)
    assert response.status_code == 200 and "Not quite" in response.text
    assert page["context"]["question"] in response.text


@pytest.fixture
def long_client(db_url, tmp_path):
    """Test Study A with one 12-step round per task: long enough for placements."""
    source = (SERVER_STUDIES / "test_a.toml").read_text()
    source = source.replace('id = "test_a"', 'id = "long_a"').replace("max_steps = 4",
                                                                       "max_steps = 12")
    source = re.sub(r"episodes = 2", "episodes = 1", source)
    path = Path(tmp_path) / "long_a.toml"
    path.write_text(source)
    with TestClient(create_app(make_settings(db_url, tmp_path, studies=[path]))) as client:
        yield client


def _on_product(dom, state: dict) -> int:
    product = getattr(getattr(dom, "spec", None), "product", None)
    if product:
        return len(state[product])
    return len(state["red"]) + len(state["green"])


def test_the_panel_names_the_goal_and_preference_and_follows_each_step(long_client):
    record = run_session(long_client, "long_a", Bot(np.random.default_rng(5), simulated=True))
    option = {}
    placed = 0
    for sub in record.submissions:
        ctx = sub.context
        if sub.kind == "preference":
            option[ctx["domain"]] = sub.payload["option"]
        if sub.kind not in ("action", "feedback"):
            continue
        dom = get_domain(ctx["domain"])
        state = ctx["state"] if sub.kind == "action" else ctx["state_after"]
        panel = ctx["panel"]
        pref = panel["preference"]
        assert pref["key"] == option[ctx["domain"]] and not pref["reused"]
        assert pref["text"] == dom.preference_descriptions[pref["key"]]  # verbatim
        goal = panel["goal"]
        if not goal["rows"]:  # block sorting: the count in the bins, the rule is the choice
            assert goal["done"] == _on_product(dom, state) and goal["total"] == 9
            assert goal["preference_heading"] == "your sorting rule"
        else:
            recipe = state["recipe"]
            assert [r["need"] for r in goal["rows"]] == list(recipe.values())
            assert goal["total"] == sum(recipe.values())
            on = [dom.goal_class(i) for i in state[dom.spec.product]]
            assert [r["done"] for r in goal["rows"]] == [min(on.count(c), n)
                                                         for c, n in recipe.items()]
            if sub.kind == "feedback" and ctx["human_action"]["key"].startswith("PUT") and \
                    ctx["human_action"]["key"].endswith("sandwich"):
                placed += 1
        assert sub.context["progress"]["max_steps"] == 12
    assert placed, "no ingredient was placed: the update after a placement was not seen"


def test_study_b_says_the_preference_is_reused_and_shows_the_practice_one(app_client):
    record = run_session(app_client, "test_b", Bot(np.random.default_rng(6)))
    panels = [(s.context["progress"]["task"], s.context["panel"]["preference"])
              for s in record.submissions if s.kind == "action"]
    practice = {p["text"] for t, p in panels if t == 0}
    assert practice == {"Cheese before sauce"}
    chosen = record.of_kind("preference")[0].payload["option"]
    first = [p for t, p in panels if t == 1]
    second = [p for t, p in panels if t == 2]
    assert first and second
    assert all(p["key"] == chosen and not p["reused"] for p in first)
    assert all(p["key"] == chosen and p["reused"] for p in second)
    intros = [s.context["reused_preference"] for s in record.of_kind("condition_intro")]
    assert intros[0] is None and intros[1]["key"] == chosen  # the second part says so first
    html = app_client.get(f"/s/{record.token}").text  # the completion page: no panel
    assert "Your task" not in html


def test_a_forced_wait_says_so_and_is_preselected_but_still_stored(app_client):
    bot = Bot(np.random.default_rng(8))
    token, page = start(app_client, "test_a")
    for _ in range(200):
        if page["kind"] == "action" and page["context"]["forced_wait"]:
            break
        page = submit(app_client, token, page, bot.answer(page)).json()
    else:
        raise AssertionError("no forced Wait step")
    assert [a["key"] for a in page["context"]["human_actions"]] == ["WAIT"]
    html = app_client.get(f"/s/{token}").text
    assert "waiting is your only choice" in html
    assert re.search(r'value="WAIT" required\s+checked', html)
    response = app_client.post(f"/s/{token}", data={
        "position": str(page["position"]), "kind": "action", "action": "WAIT",
        "client_time": "2026-01-01T00:00:00+00:00"})
    feedback = app_client.get(f"/api/v1/sessions/{token}").json()
    assert response.status_code == 200 and feedback["kind"] == "feedback"
    assert feedback["context"]["human_action"]["key"] == "WAIT"
    assert feedback["context"]["robot_unchosen"]  # the robot's other actions are still asked


_TAG = re.compile(r"<[^>]+>")
_ATTR = re.compile(r'\b(?:alt|title|aria-label)="([^"]*)"')


def visible_text(html: str) -> str:
    """The words a participant sees or hears: body text, alt, title and aria-label values."""
    body = html.split("<body", 1)[1]
    body = re.sub(r"<(script|style)\b.*?</\1>", " ", body, flags=re.S)
    body = re.sub(r'<span class="code" id="completion-code">[^<]*</span>', " ", body)
    body = re.sub(r"Consent form version [^<]*\.", " ", body)
    words = _TAG.sub(" ", body) + " " + " ".join(_ATTR.findall(html))
    return html_lib.unescape(re.sub(r"\s+", " ", words))


@pytest.mark.parametrize("study", ["test_a", "test_b"])
def test_no_page_shows_an_internal_key(app_client, study):
    """Every page kind of a whole session, and every action label each step offered."""
    bot = Bot(np.random.default_rng(9))
    token, page = start(app_client, study)
    kinds = set()
    for _ in range(400):
        html = app_client.get(f"/s/{token}").text
        text = visible_text(html)
        assert internal_words(text) == [], (page["kind"], internal_words(text), text[:3000])
        kinds.add(page["kind"])
        if page["kind"] == "complete":
            break
        page = submit(app_client, token, page, bot.answer(page)).json()
    expected = {"consent", "demographics", "instructions", "quiz", "action", "feedback",
                "task_done", "complete"}
    assert expected <= kinds
