"""The form parser: contract payloads from browser fields; anything else is a ValueError."""

from __future__ import annotations

from urllib.parse import urlencode

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.web import forms
from tests.web.conftest import TestClient, pages_app
from tests.web.fakeflow import TOKEN, FakeFlow, contexts, one_page_each

CONTEXTS = contexts()
FORM = {"content-type": "application/x-www-form-urlencoded"}
KINDS = sorted(forms.KINDS)
names = st.one_of(
    st.sampled_from(["position", "kind", "consent", "option", "action", "feedback", "client_time",
                     "age", "gender", "familiarity", "comments", "robot_label:WAIT",
                     "human_label:WAIT", "robot_label:PICK cheese storage", "robot_label:nope"]),
    st.text(max_size=20),
)
values = st.one_of(
    st.sampled_from(["", "0", "5", "accept", "reject", "none", "yes", "A", "WAIT", "nan", "1e400",
                     "2026-01-02T03:04:05Z", "female"]),
    st.text(max_size=30),
)
items = st.lists(st.tuples(names, values), max_size=25)


@given(kind=st.sampled_from(KINDS), pairs=items)
@settings(max_examples=300, deadline=None)
def test_parser_returns_a_payload_or_a_value_error(kind, pairs):
    try:
        fields = forms.fields_of(pairs)
        payload = forms.parse_payload(kind, fields, CONTEXTS.get(kind, CONTEXTS["feedback"]))
    except ValueError as exc:
        assert str(exc)  # a sentence to show, never an empty message
        return
    assert isinstance(payload, dict)
    if kind == "feedback":
        assert payload["feedback"] in ("accept", "reject", None)
        assert all(isinstance(v, bool) for v in payload["robot_labels"].values())


@given(pairs=items, kind=st.sampled_from(KINDS), with_envelope=st.booleans())
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_no_posted_form_makes_the_page_fail(monkeypatch, pairs, kind, with_envelope):
    fake = FakeFlow(one_page_each())
    fake.index = [p.kind for p in fake.pages].index(kind) if kind in CONTEXTS else 0
    page = fake.pages[fake.index]
    if with_envelope:
        pairs = [("position", str(page.position)), ("kind", page.kind), *pairs]
    monkeypatch.setattr("app.web.pages.flow", fake)
    with TestClient(pages_app(), follow_redirects=False) as client:
        response = client.post(f"/s/{TOKEN}", content=urlencode(pairs), headers=FORM)
    assert response.status_code in (303, 400, 413, 415, 422)


def test_repeated_fields_are_malformed():
    with pytest.raises(ValueError, match="more than once"):
        forms.fields_of([("option", "A"), ("option", "B")])


def test_binary_fields_are_malformed():
    with pytest.raises(ValueError, match="only text"):
        forms.fields_of([("file", b"x")])


def test_too_many_fields_are_malformed():
    with pytest.raises(ValueError, match="more than"):
        forms.fields_of((f"f{i}", "x") for i in range(forms.MAX_FIELDS + 1))


@pytest.mark.parametrize("value", ["maybe", "ACCEPT", "1"])
def test_a_label_must_be_accept_or_reject(value):
    fields = {"feedback": "accept", "robot_label:WAIT": value}
    with pytest.raises(ValueError, match="accept or reject"):
        forms.parse_feedback(fields, CONTEXTS["feedback"])


def test_study_a_feedback_is_required_study_b_optional():
    with pytest.raises(ValueError, match="acceptable"):
        forms.parse_feedback({}, CONTEXTS["feedback"])
    optional = contexts(study_b=True)["feedback"]
    assert forms.parse_feedback({"feedback": "none"}, optional)["feedback"] is None
    assert forms.parse_feedback({}, optional) == {"feedback": None, "robot_labels": {},
                                                  "human_labels": {}}


def test_missing_labels_name_every_unlabelled_action():
    with pytest.raises(forms.IncompleteForm) as info:
        forms.parse_feedback({"feedback": "accept", "human_label:WAIT": "reject"},
                             CONTEXTS["feedback"])
    assert info.value.missing == [
        "robot_label:PICK cheese storage", "robot_label:PICK bread_slice storage",
        "robot_label:WAIT", "human_label:PICK ham workspace",
    ]


def test_labels_not_offered_are_passed_on_for_the_flow_to_refuse():
    optional = contexts(study_b=True)["feedback"]
    payload = forms.parse_feedback({"robot_label:FLY away": "accept"}, optional)
    assert payload["robot_labels"] == {"FLY away": True}


@pytest.mark.parametrize(("raw", "expected"), [("42", 42), ("-3", -3), ("2.5", 2.5)])
def test_numbers_are_typed(raw, expected):
    answers = forms.parse_survey({"age": raw}, CONTEXTS["demographics"]["fields"])
    assert answers == {"age": expected} and type(answers["age"]) is type(expected)


@pytest.mark.parametrize("raw", ["nan", "inf", "1e999", "12abc"])
def test_non_finite_or_wordy_numbers_are_refused(raw):
    with pytest.raises(ValueError, match="number"):
        forms.parse_survey({"age": raw}, CONTEXTS["demographics"]["fields"])


def test_select_answers_must_be_offered_choices():
    with pytest.raises(ValueError, match="listed"):
        forms.parse_survey({"gender": "robot"}, CONTEXTS["demographics"]["fields"])


def test_consent_needs_the_ticked_box():
    assert forms.parse_consent({"consent": "yes"}) == {"consent": True}
    with pytest.raises(ValueError, match="tick"):
        forms.parse_consent({})


@pytest.mark.parametrize("envelope", [{"position": "-1", "kind": "consent"},
                                      {"position": "1" * 10, "kind": "consent"},
                                      {"position": "3"}])
def test_bad_envelopes(envelope):
    with pytest.raises(ValueError):
        forms.parse_envelope(envelope)


def test_client_time_must_be_iso():
    context = CONTEXTS["feedback"] | {"label_unchosen": False}
    with pytest.raises(ValueError, match="time"):
        forms.parse_feedback({"feedback": "accept", "client_time": "yesterday"}, context)


def test_the_action_carries_the_client_time_when_stamped():
    fields = {"action": "WAIT", "client_time": "2026-01-02T03:04:05.123Z"}
    assert forms.parse_payload("action", fields, CONTEXTS["action"]) == {
        "action": "WAIT", "client_time": "2026-01-02T03:04:05.123Z"}
    assert forms.parse_payload("action", {"action": "WAIT"}, CONTEXTS["action"]) == {
        "action": "WAIT"}
