"""Participant-visible text is escaped everywhere, whatever the template is called."""

from __future__ import annotations

from urllib.parse import urlencode

from app.study.flow import Page
from app.web.templating import build_environment
from tests.web.fakeflow import TOKEN, act

SCRIPT = '<script>alert("x")</script>'
ATTR = '"><img src=x onerror=alert(1)>'


def test_autoescape_does_not_depend_on_the_file_suffix(tmp_path):
    (tmp_path / "note.jinja").write_text("{{ v }}")
    (tmp_path / "note.txt").write_text("{{ v }}")
    env = build_environment(tmp_path)
    for name in ("note.jinja", "note.txt"):
        assert env.get_template(name).render(v=SCRIPT) == (
            "&lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt;"
        )


def test_context_text_is_escaped_on_every_page(client, fake_flow):
    for index, page in enumerate(fake_flow.pages):
        context = dict(page.context, study_title=SCRIPT)
        if page.kind == "action":
            context["human_actions"] = [act(ATTR, SCRIPT)]
            context["state_text"] = SCRIPT
        if page.kind == "feedback":
            context["robot_action"] = act("WAIT", SCRIPT)
            context["robot_unchosen"] = [act(ATTR, SCRIPT)]
        if page.kind == "consent":
            context["consent_text"] = SCRIPT + "\n\n" + SCRIPT
        if page.kind == "instructions":
            context["text"] = SCRIPT
        if "panel" in context:
            context["panel"] = {**context["panel"], "title": SCRIPT,
                                "preference": {"key": "A", "text": SCRIPT, "reused": True}}
        if page.kind == "quiz":
            context.update(question=SCRIPT, choices=[ATTR, SCRIPT], wrong_answer=ATTR,
                           explanation=SCRIPT)
        if page.kind in ("round_done", "task_done"):
            context["round"] = {**context["round"], "made": SCRIPT}
        fake_flow.pages[index] = Page(page.kind, page.position, context)
        fake_flow.index = index
        html = client.get(f"/s/{TOKEN}").text
        assert "<script>alert" not in html, page.kind
        assert "<img src=x" not in html, page.kind
        assert "&lt;script&gt;" in html, page.kind


def test_submitted_free_text_comes_back_escaped(client, fake_flow):
    fake_flow.index = 1  # demographics
    page = fake_flow.pages[1]
    body = urlencode({"position": page.position, "kind": page.kind, "age": "x",
                      "comments": ATTR + SCRIPT})
    response = client.post(f"/s/{TOKEN}", content=body,
                           headers={"content-type": "application/x-www-form-urlencoded"})
    assert response.status_code == 422
    assert "<script>alert" not in response.text and "<img src=x" not in response.text
    assert "&#34;&gt;&lt;img src=x" in response.text
