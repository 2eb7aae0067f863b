"""Bad input: schemathesis on the JSON API, hypothesis on the domain and HTML form parsers, and
hand-made hostile requests. Every one is answered 4xx (never 5xx) and stores nothing.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
import urllib.parse
from collections import Counter

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.specs.openapi.checks import positive_data_acceptance
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import models
from app.study.forms import LABEL_PREFIXES
from app.study.registry import PAGE_KINDS
from tests.bots import API, Bot
from tests.system import live
from tests.system.checks import engine_for

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)

CASES: Counter = Counter()
# Schema-valid requests may still be refused 4xx: the schema cannot say which payload a page takes.
EXCLUDED = [positive_data_acceptance]
EXAMPLES_PER_MODE = int(os.environ.get("IMPLIED_FUZZ_EXAMPLES", "200"))


# --- schemathesis on /openapi.json ------------------------------------------------------------


@pytest.fixture(scope="module")
def real_tokens(server) -> list[str]:
    """Sessions that exist, at several kinds of page, so fuzzed calls reach the flow's checks."""
    tokens = []
    with httpx.Client(base_url=server.url) as client:
        for i, stop in enumerate(["consent", "demographics", "action", "feedback"]):
            token, page = _start(client)
            bot = Bot(__import__("numpy").random.default_rng(i))
            while page["kind"] != stop:
                page = _submit(client, token, page, bot.answer(page)).json()
            tokens.append(token)
    return tokens


@pytest.fixture(scope="module")
def api_schema(server):
    """The live server's OpenAPI document, participant API operations only."""
    schema = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
    return schema.include(path_regex="^/api/v1/")


@pytest.fixture(scope="module", autouse=True)
def _report_cases():
    yield
    if CASES:
        print(f"\nschemathesis cases per operation: {dict(CASES)}; total {sum(CASES.values())}")


_pick = itertools.count()


def _aim(case, real_tokens: list[str]) -> None:
    """Point some generated cases at real sessions and the real study, so the flow is reached."""
    n = next(_pick)
    params = case.path_parameters or {}
    if "token" in params and n % 2 == 0:
        params["token"] = real_tokens[n // 2 % len(real_tokens)]
    if "study_id" in params and n % 3 == 0:
        params["study_id"] = live.TINY_STUDY_ID
    if (case.operation.path.startswith("/api/v1/session/") or case.operation.path == \
            "/api/v1/session") and n % 2 == 0:
        case.headers = {**(case.headers or {}),
                        "Authorization": f"Bearer {real_tokens[n // 2 % len(real_tokens)]}"}


@pytest.mark.parametrize("mode", [schemathesis.GenerationMode.POSITIVE,
                                  schemathesis.GenerationMode.NEGATIVE])
def test_api_conforms_and_never_5xx(api_schema, server, real_tokens, mode):
    """Generated requests, valid and invalid, on every operation: no 5xx; status codes, content
    types, headers and bodies match the schema; schema-invalid requests are rejected."""
    strategy = api_schema.as_strategy(generation_mode=mode)

    @settings(max_examples=EXAMPLES_PER_MODE, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(case=strategy)
    def check(case):
        _aim(case, real_tokens)
        CASES[f"{mode.value} {case.method} {case.operation.path}"] += 1
        case.call_and_validate(base_url=server.url, excluded_checks=EXCLUDED)

    check()


def _documented(openapi: dict, path: str, method: str) -> set[int]:
    return {int(code) for code in openapi["paths"][path][method]["responses"]}


def test_error_statuses_are_documented(server, real_tokens):
    """Malformed and oversized bodies get 4xx codes the OpenAPI document lists for the route."""
    openapi = httpx.get(f"{server.url}/openapi.json").json()
    documented = _documented(openapi, "/api/v1/sessions/{token}/submit", "post")
    url = f"{server.url}{API}/sessions/{real_tokens[0]}/submit"
    headers = {"content-type": "application/json"}
    bodies = {"truncated JSON": b'{"position": ', "not UTF-8": b"\x81\x0f\xf0{",
              "oversized body": b" " * (65 * 1024)}
    got = {k: httpx.post(url, content=v, headers=headers).status_code for k, v in bodies.items()}
    assert all(400 <= code < 500 for code in got.values()), got
    undocumented = {k: v for k, v in got.items() if v not in documented}
    assert undocumented == {}, f"documented {sorted(documented)}"


# --- hand-made hostile requests: all 4xx, nothing stored --------------------------------------


def _start(client: httpx.Client) -> tuple[str, dict]:
    response = client.post(f"{API}/studies/{live.TINY_STUDY_ID}/sessions",
                           json={"recruitment": {}, "label": None})
    assert response.status_code == 201, response.text
    return response.json()["token"], response.json()["page"]


def _submit(client: httpx.Client, token: str, page: dict, payload: dict) -> httpx.Response:
    return client.post(f"{API}/sessions/{token}/submit",
                       json={"position": page["position"], "kind": page["kind"],
                             "payload": payload})


STORED = [models.Participant, models.StudySession, models.Consent, models.Demographic,
          models.Step, models.ExplicitFeedback, models.UnchosenLabel, models.LearnerUpdate,
          models.SurveyAnswer, models.Event, models.Episode]


def row_counts(db_url: str, engine=None) -> dict[str, int]:
    """Rows in every participant-data table (through `engine` when given, else a new one)."""
    own = engine is None
    engine = engine_for(db_url) if own else engine
    try:
        with Session(engine) as db:
            return {m.__tablename__: db.scalar(select(func.count()).select_from(m))
                    for m in STORED}
    finally:
        if own:
            engine.dispose()


@pytest.fixture
def at_feedback(server):
    """A session at its first feedback page: (client, token, page)."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        token, page = _start(client)
        bot = Bot(__import__("numpy").random.default_rng(5))
        while page["kind"] != "feedback":
            page = _submit(client, token, page, bot.answer(page)).json()
        yield client, token, page


def _label_sets(page: dict) -> list[tuple[str, dict]]:
    """Feedback payloads whose label sets do not match the offered unchosen actions."""
    ctx = page["context"]
    robot = {a["key"]: True for a in ctx["robot_unchosen"]}
    human = {a["key"]: False for a in ctx["human_unchosen"]}
    offered_robot = next(iter(robot), None)
    human_offered = {a["key"] for a in ctx["human_unchosen"]} | {ctx["human_action"]["key"]}
    robot_only = [k for k in [ctx["robot_action"]["key"], *robot] if k not in human_offered]
    cases = [
        ("robot label missing", {**robot} if not robot else dict(list(robot.items())[1:])),
        ("label for a chosen action", {**robot, ctx["robot_action"]["key"]: True}),
        ("label for an unknown action", {**robot, "fly(moon)": True}),
        ("label not a boolean", {**robot, **({offered_robot: "yes"} if offered_robot else
                                              {"x": "yes"})}),
    ]
    return [(name, {"feedback": "accept", "robot_labels": labels, "human_labels": human})
            for name, labels in cases if labels != robot] + [
        ("human labels as a list", {"feedback": "accept", "robot_labels": robot,
                                    "human_labels": list(human)}),
    ] + [
        ("human label for an action only the robot had", {
            "feedback": "accept", "robot_labels": robot, "human_labels": {**human, key: True}})
        for key in robot_only[:1]
    ] + [
        ("human label for the participant's own chosen action", {
            "feedback": "accept", "robot_labels": robot,
            "human_labels": {**human, ctx["human_action"]["key"]: True}}),
        ("feedback missing", {"robot_labels": robot, "human_labels": human}),
        ("feedback not accept/reject", {"feedback": "maybe", "robot_labels": robot,
                                        "human_labels": human}),
    ]


def test_label_sets_not_matching_the_offered_actions_are_refused(server, at_feedback):
    """Every mismatching label set: 422, no step, label or update stored, still at feedback."""
    client, token, page = at_feedback
    before = row_counts(server.db_url)
    for name, payload in _label_sets(page):
        response = _submit(client, token, page, payload)
        assert response.status_code == 422, (name, response.status_code, response.text)
    assert row_counts(server.db_url) == before
    current = client.get(f"{API}/sessions/{token}").json()
    assert (current["kind"], current["position"]) == ("feedback", page["position"])


def _hostile_requests(token: str, page: dict, limit: int) -> list[tuple[str, dict]]:
    big = {"position": page["position"], "kind": page["kind"],
           "payload": {"feedback": "accept", "robot_labels": {"x" * 100: True},
                       "human_labels": {}, "pad": "y" * (limit + 10)}}
    submit = f"{API}/sessions/{token}/submit"
    good = json.dumps({"position": page["position"], "kind": page["kind"], "payload": {}})
    return [
        ("oversized JSON", dict(method="POST", url=submit, content=json.dumps(big),
                                headers={"content-type": "application/json"})),
        ("oversized, no length", dict(method="POST", url=submit,
                                      content=iter([b"{" + b" " * (limit + 10) + b"}"]),
                                      headers={"content-type": "application/json"})),
        ("text/plain body", dict(method="POST", url=submit, content=good,
                                 headers={"content-type": "text/plain"})),
        ("form body to the API", dict(method="POST", url=submit,
                                      data={"position": str(page["position"]),
                                            "kind": page["kind"]})),
        ("not JSON", dict(method="POST", url=submit, content=b"{\"position\": 1,",
                          headers={"content-type": "application/json"})),
        ("JSON array", dict(method="POST", url=submit, content=b"[1, 2]",
                            headers={"content-type": "application/json"})),
        ("payload not an object", dict(method="POST", url=submit, json={
            "position": page["position"], "kind": page["kind"], "payload": [1]})),
        ("unknown envelope field", dict(method="POST", url=submit, json={
            "position": page["position"], "kind": page["kind"], "payload": {}, "x": 1})),
        ("negative position", dict(method="POST", url=submit, json={
            "position": -1, "kind": page["kind"], "payload": {}})),
        ("unknown token", dict(method="POST", url=f"{API}/sessions/{'A' * 43}/submit",
                               json={"position": 0, "kind": "consent",
                                     "payload": {"consent": True}})),
        ("malformed token", dict(method="GET", url=f"{API}/sessions/../../etc/passwd")),
        ("unknown study", dict(method="POST", url=f"{API}/studies/no_such_study/sessions",
                               json={"recruitment": {}, "label": None})),
        ("unknown recruitment id", dict(method="POST",
                                        url=f"{API}/studies/{live.TINY_STUDY_ID}/sessions",
                                        json={"recruitment": {"EMAIL": "a@b.c"}})),
        ("bearer without token", dict(method="GET", url=f"{API}/session")),
        ("unknown image", dict(method="GET", url=f"/s/{token}/img/e999999t0.jpg")),
        ("image of nobody", dict(method="GET", url=f"/s/{'B' * 43}/img/e1t0.jpg")),
        ("unknown session page", dict(method="GET", url=f"/s/{'C' * 43}")),
        ("form to unknown session", dict(method="POST", url=f"/s/{'C' * 43}",
                                         data={"position": "0", "kind": "consent",
                                               "consent": "yes"})),
        ("JSON to the form route", dict(method="POST", url=f"/s/{token}", json={
            "position": page["position"], "kind": page["kind"]})),
        ("oversized form", dict(method="POST", url=f"/s/{token}", data={
            "position": str(page["position"]), "kind": page["kind"],
            "pad": "z" * (limit + 10)})),
    ]


def test_hostile_requests_are_4xx_and_store_nothing(server, at_feedback):
    """Oversized bodies, wrong content types, malformed JSON, unknown ids: 4xx, no rows added."""
    client, token, page = at_feedback
    before = row_counts(server.db_url)
    limit = 64 * 1024
    for name, request in _hostile_requests(token, page, limit):
        response = client.request(**request)
        assert 400 <= response.status_code < 500, (name, response.status_code,
                                                    response.text[:300])
    assert row_counts(server.db_url) == before
    current = client.get(f"{API}/sessions/{token}").json()
    assert (current["kind"], current["position"]) == ("feedback", page["position"])


# --- hypothesis: HTML form posts to a live session page ---------------------------------------

_names = st.sampled_from(["position", "kind", "consent", "option", "action", "feedback",
                          "gender", "age", "robot_label:x", "human_label:y", "client_time",
                          "csrf_token", "comments"]) | st.text(max_size=12)
_values = st.text(max_size=40) | st.sampled_from(["0", "1", "yes", "accept", "reject", "-1",
                                                   "1e309", "NaN", "<script>", "\x00"])


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(fields=st.dictionaries(_names, _values, max_size=8), keep_envelope=st.booleans())
def test_random_form_posts_never_5xx(server, at_feedback, fields, keep_envelope):
    """Arbitrary form fields posted to a session page: never 5xx; a refused post moves nothing."""
    client, token, page = at_feedback
    if keep_envelope:
        fields = {**fields, "position": str(page["position"]), "kind": page["kind"]}
    before = client.get(f"{API}/sessions/{token}").json()["position"]
    response = client.post(f"/s/{token}", data=fields, follow_redirects=False)
    assert response.status_code < 500, response.text[:300]
    if response.status_code != 303:
        assert client.get(f"{API}/sessions/{token}").json()["position"] == before


# --- hypothesis: the domains' state parser ----------------------------------------------------


def _domain_names() -> list[str]:
    from app.domains.paper import PAPER_DOMAINS as DOMAINS

    return list(DOMAINS)


_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=4)
                     | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


@st.composite
def _mutated_state(draw, name: str):
    """A valid initial state of domain `name` with a few random edits (move, copy, drop, junk)."""
    from app.domains import get_domain

    dom = get_domain(name)
    ids = sorted(str(i) for i in dom.initial_state_ids)
    raw = dom.initial_state(int(s) if (s := draw(st.sampled_from(ids))).isdigit() else s)
    data = json.loads(json.dumps(dom.state_to_dict(raw)))
    for _ in range(draw(st.integers(0, 3))):
        keys = sorted(data)
        key = draw(st.sampled_from(keys)) if keys else "x"
        edit = draw(st.sampled_from(["move", "copy", "drop", "junk", "new"]))
        items = data.get(key)
        if edit in ("move", "copy") and isinstance(items, list) and items:
            target = draw(st.sampled_from(keys))
            if isinstance(data.get(target), list):
                item = items[draw(st.integers(0, len(items) - 1))]
                if edit == "move":
                    items.remove(item)
                data[target].append(item)
        elif edit == "drop" and keys:
            data.pop(key)
        elif edit == "junk":
            data[key] = draw(_json)
        else:
            data[draw(st.text(max_size=6))] = draw(_json)
    return dom, data


@pytest.mark.parametrize("name", _domain_names())
def test_state_from_dict_accepts_or_says_why(name):
    """Any edited state dict: a ValueError, or a state that round-trips through state_to_dict."""

    @settings(max_examples=150, deadline=None)
    @given(sample=_mutated_state(name))
    def check(sample):
        dom, data = sample
        try:
            state = dom.state_from_dict(data)
        except ValueError:
            return
        assert dom.state_from_dict(dom.state_to_dict(state)) == state

    check()


# --- hypothesis: payloads shaped per page kind, hostile values, real sessions at that kind ------
# Issue 20: "schemathesis with a payload strategy per page kind (not a free-form object)". The
# schema's payload is a free-form object, so the schemathesis run above rarely reaches a kind's
# own checks. Here each kind of the registry (app.study.registry) gets payloads of its own shape,
# taken from what its bot answers on a real page (every key the page's form sends), then edited:
# a value in a right key replaced by a hostile one (huge ints, NaN, lone surrogates, NUL, long
# text, wrong types, deep nesting), keys dropped, keys added. Sent to a session standing at that
# kind: never 5xx, and a refused submission stores nothing and leaves the session where it was.

REFUSED: dict[str, set] = __import__("collections").defaultdict(set)
KIND_EXAMPLES = int(os.environ.get("IMPLIED_FUZZ_KIND_EXAMPLES", "8"))

_deep: object = 1
for _ in range(12):
    _deep = {"x": [_deep]}

_hostile_values = st.one_of(
    st.sampled_from([10**400, 2**53 + 1, -(2**53) - 1, float("nan"), float("inf"),
                     float("-inf"), -0.0, 1e308, "\ud800", "a\udfffb", "\x00", "ok\x00",
                     "x" * 20_000, "", " ", "NaN", "1e309", "<script>alert(1)</script>",
                     "'; drop table sessions; --", _deep, [], {}, None, True, False, 0, -1, 1.5]),
    st.integers(min_value=-(10**30), max_value=10**30), st.floats(),
    st.text(max_size=30), st.lists(st.integers() | st.text(max_size=4), max_size=3),
    st.dictionaries(st.text(max_size=6), st.integers() | st.booleans(), max_size=3),
).map(copy.deepcopy)  # never the shared `_deep` itself: a later edit may write into it


def _paths(value: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path in a payload (dicts two levels down: the label maps' action keys)."""
    out = []
    if isinstance(value, dict) and len(prefix) < 2:
        for key, item in value.items():
            out.append((*prefix, key))
            out += _paths(item, (*prefix, key))
    return out


@st.composite
def _kind_payload(draw, template: dict) -> dict:
    """`template` (a valid payload of one kind) with 1-3 hostile edits."""
    payload = json.loads(json.dumps(template))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(payload)
        # choices drawn the same way whatever the template (a replacement session's page may
        # offer other actions): hypothesis needs the draws to be independent of outside state
        edit = draw(st.sampled_from(["value", "value", "drop", "extra"]))
        pick = draw(st.integers(0, 2**16))
        if edit == "extra" or not paths:
            parent = payload
            if paths and draw(st.booleans()):
                inner = _get(payload, paths[pick % len(paths)])
                parent = inner if isinstance(inner, dict) else payload
            parent[draw(st.text(max_size=8) | st.sampled_from(["\ud800", "\x00", "x" * 300]))] = \
                draw(_hostile_values)
            continue
        path = paths[pick % len(paths)]
        parent = _get(payload, path[:-1])
        if not isinstance(parent, dict) or path[-1] not in parent:
            continue
        if edit == "drop":
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(_hostile_values)
    return payload


def _get(value: object, path: tuple) -> object:
    for key in path:
        value = value.get(key) if isinstance(value, dict) else None
    return value


def _walk_to(client: httpx.Client, kind: str, seed: int) -> tuple[str, dict, dict] | None:
    """A new session walked by a bot to its first `kind` page: (token, page, the bot's answer)."""
    import numpy as np

    token, page = _start(client)
    bot = Bot(np.random.default_rng(seed))
    for _ in range(200):
        if page["kind"] == kind:
            return token, page, bot.answer(page)
        if page["kind"] not in PAGE_KINDS or PAGE_KINDS[page["kind"]].submit is None:
            return None
        response = _submit(client, token, page, bot.answer(page))
        assert response.status_code == 200, (page["kind"], response.text[:300])
        page = response.json()
    return None


def _send(client: httpx.Client, token: str, page: dict, payload: dict) -> httpx.Response:
    """POST the submission as JSON the way a hostile client may (NaN, lone surrogates kept)."""
    body = json.dumps({"position": page["position"], "kind": page["kind"], "payload": payload})
    return client.post(f"{API}/sessions/{token}/submit", content=body,
                       headers={"content-type": "application/json"})


def test_kind_shaped_hostile_payloads_never_5xx(server):
    """Every page kind a bot meets on its way through the study, in the flow's order: payloads of
    that kind's shape with hostile values, sent to the session standing at it; then the bot's own
    answer moves the session on (one walk for all kinds keeps the cost small)."""
    seeds = itertools.count(100)
    statuses: dict[str, Counter] = {}
    with httpx.Client(base_url=server.url, timeout=60) as client:
        token, page = _start(client)
        bot = Bot(__import__("numpy").random.default_rng(next(seeds)))
        while PAGE_KINDS[page["kind"]].submit is not None:
            kind = page["kind"]
            if kind not in statuses:
                statuses[kind] = Counter()
                token, page = _fuzz_kind(server, client, token, page, bot.answer(page),
                                         statuses[kind], seeds)
            response = _submit(client, token, page, bot.answer(page))
            assert response.status_code == 200, (page["kind"], response.text[:300])
            page = response.json()
    print(f"\nkind-shaped payloads, statuses per kind: "
          f"{ {k: dict(v) for k, v in statuses.items()} }")
    expected = {"consent", "demographics", "quiz", "instructions", "preference", "action",
                "feedback", "task_done", "post_study"}
    assert expected <= set(statuses), sorted(statuses)
    print({k: sorted(v)[:6] for k, v in REFUSED.items()})


def _fuzz_kind(server, client: httpx.Client, token: str, page: dict, template: dict,
               statuses: Counter, seeds) -> tuple[str, dict]:
    """KIND_EXAMPLES hostile payloads of `page`'s kind; returns the session (and page) now at
    that kind (a new one walked there when an edited payload was accepted)."""
    kind = page["kind"]
    state = {"at": (token, page, template)}
    engine = engine_for(server.db_url)

    @settings(max_examples=KIND_EXAMPLES, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def check(data):
        token, page, template = state["at"]
        payload = data.draw(_kind_payload(template), label="payload")
        before = row_counts(server.db_url, engine)
        response = _send(client, token, page, payload)
        statuses[response.status_code] += 1
        if response.status_code == 422:
            REFUSED[kind].add(response.json().get("detail", "")[:60])
        assert response.status_code < 500, (kind, payload, response.text[:500])
        if response.status_code >= 400:
            assert row_counts(server.db_url, engine) == before, (kind, payload)
            now = client.get(f"{API}/sessions/{token}").json()
            assert (now["kind"], now["position"]) == (kind, page["position"]), payload
        else:  # accepted (an edit the page tolerates): a fresh session for the next example
            state["at"] = _walk_to(client, kind, next(seeds))

    @settings(max_examples=max(1, KIND_EXAMPLES // 2), deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(data=st.data())
    def check_form(data):
        """The same kind's HTML form fields (names from its payload) with hostile raw values."""
        token, page, template = state["at"]
        names = _form_names(template)
        fields = [(b"position", str(page["position"]).encode()), (b"kind", kind.encode())]
        for i in range(len(names) + 1):
            choice = data.draw(st.sampled_from(["hostile", "hostile", "drop"]))
            name = names[i].encode() if i < len(names) else data.draw(_raw_form_values)
            if choice == "hostile":
                fields.append((urllib.parse.quote_from_bytes(name).encode(),
                               data.draw(_raw_form_values)))
        body = b"&".join(k + b"=" + v for k, v in fields)
        before = row_counts(server.db_url, engine)
        response = client.post(f"/s/{token}", content=body, follow_redirects=False,
                               headers={"content-type": "application/x-www-form-urlencoded"})
        statuses[f"form {response.status_code}"] += 1
        assert response.status_code < 500, (kind, body[:300], response.text[:500])
        if response.status_code == 303:
            state["at"] = _walk_to(client, kind, next(seeds))
        else:
            assert row_counts(server.db_url, engine) == before, (kind, body[:300])
            now = client.get(f"{API}/sessions/{token}").json()
            assert (now["kind"], now["position"]) == (kind, page["position"]), body[:300]

    try:
        check()
        check_form()
    finally:
        engine.dispose()
    return state["at"][0], state["at"][1]


_FORM_PREFIX = {payload_key: prefix for prefix, payload_key in LABEL_PREFIXES.items()}
# percent-encoded raw bytes: NUL, a lone surrogate's and invalid UTF-8, huge and odd numbers
_raw_form_values = st.sampled_from(
    [b"%00", b"a%00b", b"%ED%A0%80", b"%FF%FE", b"x" * 20_000, b"1e309", b"NaN", b"-inf",
     b"-1", b"9" * 400, b"", b"yes", b"on", b"accept", b"reject", b"%3Cscript%3E"]) | \
    st.text(max_size=20).map(lambda t: urllib.parse.quote(t).encode())


def _form_names(template: dict) -> list[str]:
    """The form field names a kind's page sends for its payload (label maps: one per action)."""
    names = []
    for key, value in template.items():
        if isinstance(value, dict) and key in _FORM_PREFIX:
            names += [_FORM_PREFIX[key] + sub for sub in value]
        else:
            names.append(key)
    return names
