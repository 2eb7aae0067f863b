"""Every page kind renders its form; posts follow Post/Redirect/Get; refusals re-render the page."""

from __future__ import annotations

import re
from urllib.parse import urlencode

import pytest

from app.study.flow import GENERIC_REFUSAL, FlowError, Page
from tests.web.conftest import TestClient
from tests.web.fakeflow import HUMAN_UNCHOSEN, ROBOT_UNCHOSEN, TOKEN, FakeFlow, one_page_each
from tests.web.htmlform import parse_form

URL = f"/s/{TOKEN}"
KINDS = [p.kind for p in one_page_each()]


def goto(fake: FakeFlow, kind: str) -> Page:
    """Put the fake participant on the page of `kind`."""
    fake.index = KINDS.index(kind)
    return fake.pages[fake.index]


def post(client: TestClient, data: dict[str, str]):
    """A browser-style form post to the session URL."""
    body = urlencode(data)
    headers = {"content-type": "application/x-www-form-urlencoded"}
    return client.post(URL, content=body, headers=headers)


def envelope(page: Page) -> dict[str, str]:
    return {"position": str(page.position), "kind": page.kind}


@pytest.mark.parametrize("kind", [k for k in KINDS if k != "complete"])
def test_every_page_posts_its_position_and_kind(client, fake_flow, kind):
    page = goto(fake_flow, kind)
    response = client.get(URL)
    assert response.status_code == 200
    assert response.headers["cache-control"] == "no-store"
    assert response.headers["referrer-policy"] == "no-referrer"
    form = parse_form(response.text)
    assert form.method == "post" and form.action == URL
    assert form.hidden()["position"] == str(page.position)
    assert form.hidden()["kind"] == kind
    assert "<title>" in response.text and "Robot study" in response.text


def test_consent_shows_paragraphs_and_a_required_box(client, fake_flow):
    goto(fake_flow, "consent")
    html = client.get(URL).text
    assert html.count('<p class="text">') == 2 and "Second paragraph." in html
    box = [c for c in parse_form(html).controls if c.name == "consent"][0]
    assert box.type == "checkbox" and box.required


def test_demographics_fields_by_name_and_type(client, fake_flow):
    goto(fake_flow, "demographics")
    form = parse_form(client.get(URL).text)
    by_name = {c.name: c for c in form.controls if c.name}
    assert by_name["age"].type == "number" and by_name["age"].attrs["min"] == "18"
    assert form.radio_values("gender") == ["female", "male", "non-binary", "prefer not to say"]
    assert form.radio_values("familiarity") == [str(i) for i in range(1, 8)]
    assert by_name["country"].tag == "select" and not by_name["country"].required
    assert by_name["comments"].type == "text"


def test_preference_page_defines_its_words_before_the_options(client, fake_flow):
    page = goto(fake_flow, "preference")
    page.context["options"][0]["description"] = "Bread before cheese before meat"
    html = client.get(URL).text
    assert html.index("data-preference-notes") < html.index('name="option"')
    assert "“Bread before cheese” means every bread item goes on the sandwich" in html


def test_preference_offers_the_six_options(client, fake_flow):
    goto(fake_flow, "preference")
    html = client.get(URL).text
    assert parse_form(html).radio_values("option") == list("ABCDEF")
    assert "Option C words" in html


def test_action_page_shows_state_and_every_feasible_action(client, fake_flow):
    page = goto(fake_flow, "action")
    html = client.get(URL).text
    assert f'src="{page.context["image_url"]}"' in html
    keys = [a["key"] for a in page.context["human_actions"]]
    assert parse_form(html).radio_values("action") == keys
    assert all(a["text"] in html for a in page.context["human_actions"])


def test_feedback_page_study_a_asks_for_every_label(client, fake_flow):
    goto(fake_flow, "feedback")
    html = client.get(URL).text
    groups = parse_form(html).radio_groups()
    assert groups["feedback"] == ["accept", "reject"]
    expected = {f"robot_label:{a['key']}" for a in ROBOT_UNCHOSEN}
    expected |= {f"human_label:{a['key']}" for a in HUMAN_UNCHOSEN}
    assert {n for n in groups if ":" in n} == expected
    assert all(groups[n] == ["accept", "reject"] for n in expected)
    required = {c.name for c in parse_form(html).controls if c.required}
    assert expected | {"feedback"} <= required
    assert "/s/t/img/1_0.jpg" in html and "/s/t/img/1_1.jpg" in html
    assert "could not be carried out" not in html


def test_feedback_page_study_b_has_optional_feedback_and_no_labels(monkeypatch):
    from tests.web.conftest import pages_app

    fake = FakeFlow(one_page_each(study_b=True), index=KINDS.index("feedback"))
    monkeypatch.setattr("app.web.pages.flow", fake)
    with TestClient(pages_app(), follow_redirects=False) as client:
        form = parse_form(client.get(URL).text)
        assert form.radio_groups() == {"feedback": ["accept", "reject", "none"]}
        assert form.defaults()["feedback"] == "none"
        assert post(client, form.defaults()).status_code == 303
    assert fake.submitted[-1][2] == {"feedback": None, "robot_labels": {}, "human_labels": {}}


def test_blocked_robot_action_is_explained(client, fake_flow):
    page = goto(fake_flow, "feedback")
    page.context["robot_blocked"] = True
    assert "could not be carried out" in client.get(URL).text


def test_complete_page_shows_code_and_redirect(client, fake_flow):
    goto(fake_flow, "complete")
    html = client.get(URL).text
    assert "C0DE42" in html
    refresh = '<meta http-equiv="refresh" content="15; url=https://example.org/done?cc=C0DE42">'
    assert refresh in html
    assert "<form" not in html


def test_complete_page_ignores_a_non_http_redirect(client, fake_flow):
    page = goto(fake_flow, "complete")
    page.context["redirect_url"] = "javascript:alert(1)"
    html = client.get(URL).text
    assert "javascript:" not in html and "C0DE42" in html


def test_a_valid_post_stores_once_and_redirects_to_the_session(client, fake_flow):
    page = goto(fake_flow, "preference")
    response = post(client, {**envelope(page), "option": "D"})
    assert response.status_code == 303 and response.headers["location"] == URL
    assert response.headers["cache-control"] == "no-store"
    assert fake_flow.submitted == [(page.position, "preference", {"option": "D"})]


def test_double_submit_and_back_button_post_store_one_answer(client, fake_flow):
    page = goto(fake_flow, "preference")
    first = post(client, {**envelope(page), "option": "D"})
    again = post(client, {**envelope(page), "option": "E"})  # the same form a second time
    assert first.status_code == again.status_code == 303
    assert again.headers["location"] == URL
    assert fake_flow.submitted == [(page.position, "preference", {"option": "D"})]
    assert client.get(URL).text.count('name="kind" value="action"') == 1  # refresh: current page


@pytest.mark.parametrize("change", [{"position": "99"}, {"kind": "instructions"}])
def test_out_of_order_post_changes_nothing(client, fake_flow, change):
    page = goto(fake_flow, "preference")
    response = post(client, {**envelope(page), "option": "D", **change})
    assert response.status_code == 303 and response.headers["location"] == URL
    assert fake_flow.submitted == []


@pytest.mark.parametrize("bad", [{}, {"position": "x", "kind": "consent"},
                                 {"position": "0", "kind": "nonsense"}])
def test_a_form_without_a_valid_envelope_is_a_4xx_page(client, fake_flow, bad):
    goto(fake_flow, "consent")
    response = post(client, bad)
    assert response.status_code == 422
    assert 'role="alert"' in response.text and 'name="consent"' in response.text
    assert fake_flow.submitted == []


def test_missing_labels_are_listed_and_answers_kept(client, fake_flow):
    page = goto(fake_flow, "feedback")
    answered = {"feedback": "reject", f"robot_label:{ROBOT_UNCHOSEN[0]['key']}": "accept"}
    response = post(client, {**envelope(page), **answered})
    assert response.status_code == 422
    alert = re.search(r'<div class="alert error".*?</div>', response.text, re.S).group(0)
    for act in ROBOT_UNCHOSEN[1:] + HUMAN_UNCHOSEN:
        assert act["text"] in alert
    assert ROBOT_UNCHOSEN[0]["text"] not in alert
    kept = parse_form(response.text).defaults()
    assert kept["feedback"] == "reject"
    assert kept[f"robot_label:{ROBOT_UNCHOSEN[0]['key']}"] == "accept"
    assert response.text.count("label-row missing") == len(ROBOT_UNCHOSEN) + len(HUMAN_UNCHOSEN) - 1
    assert fake_flow.submitted == []


def test_a_full_feedback_form_becomes_the_contract_payload(client, fake_flow):
    page = goto(fake_flow, "feedback")
    labels = {f"robot_label:{a['key']}": "accept" for a in ROBOT_UNCHOSEN}
    labels |= {f"human_label:{a['key']}": "reject" for a in HUMAN_UNCHOSEN}
    data = {**envelope(page), "feedback": "accept", "client_time": "2026-01-02T03:04:05.000Z",
            **labels}
    assert post(client, data).status_code == 303
    assert fake_flow.submitted[0][2] == {
        "feedback": "accept",
        "robot_labels": {a["key"]: True for a in ROBOT_UNCHOSEN},
        "human_labels": {a["key"]: False for a in HUMAN_UNCHOSEN},
        "client_time": "2026-01-02T03:04:05.000Z",
    }


def test_a_flow_refusal_rerenders_the_page_with_its_status(client, fake_flow):
    page = goto(fake_flow, "demographics")
    fake_flow.refuse = FlowError(422, "please answer: gender", {"missing": ["gender"]},
                                 say="Please answer every question.")
    response = post(client, {**envelope(page), "age": "41"})
    assert response.status_code == 422
    assert "Please answer every question." in response.text
    assert "please answer: gender" not in response.text  # the technical text stays in the log
    assert "<li>Gender</li>" in response.text
    assert parse_form(response.text).defaults()["age"] == "41"


def test_a_refusal_without_a_sentence_shows_the_generic_one_not_the_keys(client, fake_flow):
    page = goto(fake_flow, "action")
    fake_flow.refuse = FlowError(422, "illegal action 'PICK unicorn storage'; legal: ['WAIT']",
                                 {"unknown": ["PICK unicorn storage"]})
    response = post(client, {**envelope(page), "action": "PICK unicorn storage"})
    assert response.status_code == 422
    assert "unicorn" not in response.text and "legal:" not in response.text
    assert GENERIC_REFUSAL in response.text


def test_flow_label_refusal_names_the_actions(client, fake_flow):
    page = goto(fake_flow, "feedback")
    key = HUMAN_UNCHOSEN[0]["key"]
    fake_flow.refuse = FlowError(422, "human actions: missing labels", {"missing": [key],
                                                                        "agent": "human"})
    fake_flow.pages[fake_flow.index] = Page("feedback", page.position,
                                            {**page.context, "label_unchosen": False})
    response = post(client, {**envelope(page), "feedback": "accept"})
    assert response.status_code == 422
    assert f"<li>You: {HUMAN_UNCHOSEN[0]['text']}</li>" in response.text


def test_survey_answers_are_typed(client, fake_flow):
    page = goto(fake_flow, "demographics")
    data = {**envelope(page), "age": "41", "gender": "female", "familiarity": "5",
            "country": "", "comments": "  hi  "}
    assert post(client, data).status_code == 303
    assert fake_flow.submitted[0][2] == {"age": 41, "gender": "female", "familiarity": "5",
                                          "comments": "hi"}


def test_text_in_a_number_field_is_a_422_page(client, fake_flow):
    page = goto(fake_flow, "demographics")
    response = post(client, {**envelope(page), "age": "forty"})
    assert response.status_code == 422 and "Age: please enter a number." in response.text
    assert fake_flow.submitted == []


@pytest.mark.parametrize("token", [TOKEN[:-1] + "y", "short", "a" * 200])
def test_unknown_sessions_are_404_pages(client, token):
    for response in (client.get(f"/s/{token}"), client.post(f"/s/{token}", data={"x": "1"})):
        assert response.status_code == 404
        assert "not valid" in response.text
        assert response.headers["referrer-policy"] == "no-referrer"


def test_oversized_and_non_form_bodies_are_refused(client, fake_flow):
    page = goto(fake_flow, "consent")
    big = post(client, {**envelope(page), "consent": "yes", "pad": "x" * 70_000})
    assert big.status_code == 413
    as_json = client.post(URL, json={**envelope(page), "consent": "yes"})
    assert as_json.status_code == 415
    assert fake_flow.submitted == []


def test_multipart_forms_work_but_files_are_refused(client, fake_flow):
    page = goto(fake_flow, "consent")
    assert client.post(URL, data={**envelope(page), "consent": "yes"},
                       files={"f": ("a.txt", b"hi")}).status_code == 400
    assert client.post(URL, data={**envelope(page), "consent": "yes"},
                       files=[]).status_code == 303
    assert fake_flow.submitted == [(page.position, "consent", {"consent": True})]


def test_start_form_carries_recruitment_ids_and_creates_on_post_only(client, fake_flow):
    query = "PROLIFIC_PID=5f1a2b3c4d5e6f7a8b9c0d1e&STUDY_ID=st1&SESSION_ID=se1&evil=1"
    page = client.get(f"/start/demo?{query}")
    assert page.status_code == 200 and fake_flow.started == []
    form = parse_form(page.text)
    ids = {"PROLIFIC_PID": "5f1a2b3c4d5e6f7a8b9c0d1e", "STUDY_ID": "st1", "SESSION_ID": "se1"}
    assert form.hidden() == {**ids, "begin": "1"}
    response = client.post("/start/demo", data=form.defaults())
    assert response.status_code == 303 and response.headers["location"] == URL
    assert fake_flow.started == [("demo", ids, None)]
    assert client.get("/start/nope").status_code == 404
    assert client.post("/start/nope", data={"label": "P1"}).status_code == 404
    assert "Demo study" in page.text


def test_landing_lists_open_studies_or_goes_to_the_default(fake_flow):
    from tests.web.conftest import pages_app

    with TestClient(pages_app(), follow_redirects=False) as client:
        html = client.get("/").text
        assert 'href="/start/demo"' in html and "Other &lt;study&gt;" in html
    with TestClient(pages_app(default_study="other"), follow_redirects=False) as client:
        response = client.get("/")
        assert response.status_code == 303 and response.headers["location"] == "/start/other"
        response = client.get("/?PROLIFIC_PID=abc&utm=x")
        assert response.headers["location"] == "/start/other?PROLIFIC_PID=abc"


def test_participant_number_box_only_when_the_study_turns_it_on(client, fake_flow):
    """Issue 23 item 6: a number typed on the welcome page is stored as the label, which the
    de-identified export includes, so there is no box (and nothing stored) unless asked for."""
    study = client.app.state.studies["demo"]
    assert 'name="label"' not in client.get("/start/demo").text
    assert client.post("/start/demo", data={"label": "PID-5f1a2b"}).status_code == 303
    assert fake_flow.started == [("demo", {}, None)]  # typed anyway: not stored
    client.cookies.clear()  # a new browser
    study.participant_number = True
    try:
        assert 'name="label"' in client.get("/start/demo").text
        fake_flow.started.clear()
        assert client.post("/start/demo", data={"label": " P07 "}).status_code == 303
        assert fake_flow.started == [("demo", {}, "P07")]
    finally:
        study.participant_number = False
    assert client.post("/start/demo", data={"PROLIFIC_PID": "<x>"}).status_code == 422


def test_paragraphs_reflow_the_study_files_line_breaks():
    from app.web.templating import paragraphs

    text = "One line\n  broken here.\n\nSecond\r\nparagraph.\n \n"
    assert paragraphs(text) == ["One line broken here.", "Second paragraph."]


def test_progress_names_the_practice_and_counts_steps_from_one(client, fake_flow):
    page = goto(fake_flow, "action")
    page.context["progress"] = {"task": 0, "tasks": 2, "episode": 1, "episodes": 1, "step": 0}
    html = client.get(URL).text
    assert "Practice" in html and "Step 1" in html and "Task 0" not in html
    page.context["progress"] = {"task": 2, "tasks": 2, "episode": 3, "episodes": 3, "step": 4}
    html = client.get(URL).text
    assert "Task 2 of 2" in html and "Round 3 of 3" in html and "Step 5" in html


def test_label_shortcuts_appear_only_when_the_study_turns_them_on(client, fake_flow):
    """A bulk 'mark the rest' answer may bias labels, so study.js adds it only on request."""
    page = goto(fake_flow, "feedback")
    page.context["label_shortcuts"] = True
    assert client.get(URL).text.count("data-shortcuts") == 2
    page.context["label_shortcuts"] = False
    assert "data-shortcuts" not in client.get(URL).text


def test_shipped_studies_leave_label_shortcuts_off():
    from pathlib import Path

    from app.study.config import parse_study

    for path in sorted(Path(__file__).resolve().parents[2].joinpath("studies").glob("*.toml")):
        assert parse_study(path.read_text()).label_shortcuts is False, path


@pytest.mark.parametrize("kind", ["action", "feedback", "round_done", "task_done"])
def test_step_pages_carry_the_task_panel_before_the_questions(client, fake_flow, kind):
    goto(fake_flow, kind)
    html = client.get(URL).text
    assert html.count('<aside class="task-panel" aria-label="Your task"') == 1
    panel = html.index('<aside class="task-panel"')
    submit = html.index('type="submit"')
    assert panel < submit
    if kind in ("action", "feedback"):  # panel, then the pictures, then the questions
        pictures = html.index('<figure class="scene">')
        assert panel < pictures < html.index("<fieldset", pictures) < submit
        where = html.split("<aside", 1)[1]
        assert "Step 3" in where and "at most" not in where  # no step cap (issue 23)
    assert re.search(r'commandfor="instructions-dialog"\s+command="show-modal"', html)
    assert html.count('<dialog id="instructions-dialog"') == 1 and "Judge the robot." in html


def test_the_panel_shows_counts_done_and_needed_and_the_preference_verbatim(client, fake_flow):
    goto(fake_flow, "action")
    aside = client.get(URL).text.split("<aside", 1)[1].split("</aside>", 1)[0]
    assert "2 bread slices" in aside and "1 done, 1 still needed" in aside
    assert "1 ham" in aside and ">done<" in aside
    assert '<span class="key">A.</span> <q>Bread before cheese</q>' in aside
    assert '<progress id="session-progress" max="100" value="12">' in aside
    fake_flow.pages[fake_flow.index].context["panel"]["preference"]["reused"] = True
    aside = client.get(URL).text.split("<aside", 1)[1]
    assert "preference you chose before the first part" in aside


def test_block_sorting_panel_shows_the_rule_and_the_blocks_in_bins(client, fake_flow):
    goto(fake_flow, "task_done")
    html = client.get(URL).text
    assert "In a bin: <span data-panel-done>4</span> of 9 blocks." in html
    assert "your sorting rule" in html and "Round 2:" in html and "step limit of 60" in html


def test_a_forced_wait_is_explained_and_preselected(client, fake_flow):
    page = goto(fake_flow, "action")
    fake_flow.pages[fake_flow.index] = Page("action", page.position, {
        **page.context, "human_actions": [{"key": "WAIT", "text": "Wait (do nothing this step)"}],
        "forced_wait": True})
    html = client.get(URL).text
    assert 'id="forced-wait"' in html and "waiting is your only choice" in html
    assert "You will still be asked about the robot's action" in html  # Study A: required
    assert re.search(r'value="WAIT" required\s+checked', html)
    fake_flow.pages[fake_flow.index].context["feedback_optional"] = True  # Study B (issue 23)
    optional = client.get(URL).text
    assert "You can still tell the robot what you think of its action" in optional
    assert "You will still be asked" not in optional
    assert post(client, {**envelope(page), "action": "WAIT"}).status_code == 303
    assert fake_flow.submitted[-1][2] == {"action": "WAIT"}


def test_the_quiz_page_posts_the_answer_and_shows_an_explanation(client, fake_flow):
    page = goto(fake_flow, "quiz")
    html = client.get(URL).text
    assert "Question 1 of 2" in html and 'id="quiz-explanation"' not in html
    refused = post(client, envelope(page))
    assert refused.status_code == 422 and "Please choose an answer." in refused.text
    assert post(client, {**envelope(page), "answer": "Always"}).status_code == 303
    assert fake_flow.submitted[-1] == (page.position, "quiz", {"answer": "Always"})
    fake_flow.index = KINDS.index("quiz")
    fake_flow.pages[fake_flow.index] = Page("quiz", page.position, {
        **page.context, "wrong_answer": "Always", "explanation": "Only when it helps."})
    html = client.get(URL).text
    assert 'data-wrong-answer="Always"' in html and "Only when it helps." in html


@pytest.mark.parametrize("kind", ["round_done", "task_done"])
def test_summary_pages_post_an_empty_answer(client, fake_flow, kind):
    page = goto(fake_flow, kind)
    html = client.get(URL).text
    assert ("Round 1 done" if kind == "round_done" else "Task done") in html
    assert post(client, envelope(page)).status_code == 303
    assert fake_flow.submitted[-1] == (page.position, kind, {})
