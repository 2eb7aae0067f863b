"""LLM implication models against a local OpenAI-compatible server (a thread on 127.0.0.1:0)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from http.server import ThreadingHTTPServer

import numpy as np
import pytest

from app.learning.evidence import Options
from app.learning.implication import fixed_labels, get_implication
from app.learning.llm import LLMClient, LLMContext, group_steps, parse_answer
from tests.learning.fake_openai import answer_with, base_url, serving, shape_of


@pytest.fixture
def server() -> Iterator[ThreadingHTTPServer]:
    with serving(lambda prompt: "{}") as httpd:
        yield httpd


def _client(httpd: ThreadingHTTPServer) -> LLMClient:
    return LLMClient(base_url(httpd), "test-model", api_key="k3y", timeout=5)


def _options(t: int, agent: str, keys: list[str], chosen: int, direct: bool) -> Options:
    n = len(keys)
    return Options(
        t=t, collaborator=agent, modality="explicit" if agent == "robot" else "implicit",
        keys=tuple(keys), r_goal=np.zeros(n), phi=np.zeros((n, 2)), chosen=chosen, direct=direct,
        state_text=f"- human_hand: (empty)\n- robot_hand: (empty)\n- mid: step{t}",
    )


def history(steps: int, episodes: int = 1) -> list[Options]:
    """Block-sorting-like history: robot 3 keys, human 2 keys, alternating feedback."""
    out = []
    for _ in range(episodes):
        for t in range(steps):
            out.append(_options(t, "robot", ["PICK blue_square left", "PLACE x mid", "WAIT"],
                                t % 3, direct=t % 2 == 0))
            out.append(_options(t, "human", ["PICK pink_square mid", "WAIT"], 0, direct=True))
    return out


def _ctx(httpd: ThreadingHTTPServer, **kw: object) -> LLMContext:
    kw.setdefault("belief", np.full((10, 2), np.sqrt(0.5)))
    kw.setdefault("feature_names", ("blue_square", "pink_square"))
    return LLMContext(_client(httpd), "block_sorting", **kw)  # type: ignore[arg-type]


def test_request_is_an_openai_chat_completion(server: ThreadingHTTPServer) -> None:
    server.answer = lambda prompt: '{"ok": true}'  # type: ignore[attr-defined]
    assert _client(server).complete("hello") == '{"ok": true}'
    (req,) = server.requests  # type: ignore[attr-defined]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer k3y"
    body = req["body"]
    assert body["model"] == "test-model" and body["temperature"] == 0
    assert body["messages"] == [{"role": "user", "content": "hello"}]
    assert body["response_format"] == {"type": "json_object"}


def test_labels_come_from_the_answer(server: ThreadingHTTPServer) -> None:
    # every robot alternative accepted, every human alternative rejected: differs from fixed
    server.answer = answer_with(  # type: ignore[attr-defined]
        lambda agent, key: "accepted" if agent == "Robot" else "rejected"
    )
    hist = history(3)
    labels, info = get_implication("llm_hb")(hist, None, np.random.default_rng(0), llm=_ctx(server))
    for o, lab in zip(hist, labels, strict=True):
        assert set(lab) == set(o.unchosen)
        assert all(v is (o.collaborator == "robot") for v in lab.values())
    assert info["llm_calls"] == 3 and info["fallbacks"] == []
    # the prompt of the last step carries history and belief, labelled per the paper's layout
    prompt = server.requests[-1]["body"]["messages"][0]["content"]  # type: ignore[attr-defined]
    assert "Current step (Task 1, Step 2):" in prompt and "Step 1\n  State:" in prompt
    assert "- blue square to red bin: 10/10 strong accept" in prompt


def test_invalid_json_falls_back_to_fixed(server: ThreadingHTTPServer) -> None:
    server.answer = lambda prompt: "Sure! Robot: accepted"  # type: ignore[attr-defined]
    hist = history(2)
    labels, info = get_implication("llm")(hist, None, None, llm=_ctx(server))
    assert labels == fixed_labels(hist)
    assert len(info["fallbacks"]) == 4
    assert all(f["reason"].startswith("invalid JSON") for f in info["fallbacks"])


def test_missing_action_falls_back_for_that_action_only(server: ThreadingHTTPServer) -> None:
    def answer(prompt: str) -> str:
        shape = shape_of(prompt)
        shape["Robot"].pop("WAIT", None)
        return json.dumps({a: dict.fromkeys(keys, "accepted") for a, keys in shape.items()})

    server.answer = answer  # type: ignore[attr-defined]
    hist = history(1)  # robot chose index 0 with positive feedback: fixed says others rejected
    labels, info = get_implication("llm_h")(hist, None, None, llm=_ctx(server))
    assert labels[0] == {"PLACE x mid": True, "WAIT": False}
    assert labels[1] == {"WAIT": True}
    assert info["fallbacks"] == [
        {"task": 1, "t": 0, "agent": "Robot", "fixed_keys": ["WAIT"], "reason": "missing actions"}
    ]


def test_bad_label_and_fenced_answers() -> None:
    parsed, problem = parse_answer('```json\n{"Robot": {"WAIT": "maybe", "PICK a b (meat)": '
                                   '"rejected"}, "Human": {}}\n```')
    assert parsed == {"Robot": {"PICK a b": False}, "Human": {}}
    assert problem is not None and "maybe" in problem
    assert parse_answer("[1, 2]")[1] == "answer is not a JSON object"


def test_unreachable_endpoint_falls_back(server: ThreadingHTTPServer) -> None:
    ctx = _ctx(server)
    ctx.client.base_url = "http://127.0.0.1:9"  # discard port: connection refused
    hist = history(1)
    labels, info = get_implication("llm_b")(hist, None, None, llm=ctx)
    assert labels == fixed_labels(hist)
    assert all(f["reason"].startswith("request failed") for f in info["fallbacks"])


def test_past_steps_are_asked_once(server: ThreadingHTTPServer) -> None:
    server.answer = answer_with(lambda agent, key: "accepted")  # type: ignore[attr-defined]
    ctx = _ctx(server)
    model = get_implication("llm_hb")
    model(history(2), None, None, llm=ctx)
    _, info = model(history(3), None, None, llm=ctx)
    assert info["llm_calls"] == 1 and len(server.requests) == 3  # type: ignore[attr-defined]


def test_tasks_restart_when_t_goes_back(server: ThreadingHTTPServer) -> None:
    hist = history(2, episodes=2)
    assert [task for task, _ in group_steps(hist)] == [1, 1, 2, 2]
    server.answer = answer_with(lambda agent, key: "rejected")  # type: ignore[attr-defined]
    get_implication("llm_h")(hist, None, None, llm=_ctx(server))
    prompt = server.requests[-1]["body"]["messages"][0]["content"]  # type: ignore[attr-defined]
    assert re.search(r"Task 1:\n.*\n\nStep 0", prompt) and "Task 2:" in prompt
    assert "Current step (Task 2, Step 1):" in prompt


def test_missing_context_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="needs llm=LLMContext"):
        get_implication("llm")(history(1), None, None)
    ctx = LLMContext(LLMClient("http://127.0.0.1:9", "m"), "sandwich")
    with pytest.raises(ValueError, match="goals has 0 entries"):
        get_implication("llm")(history(1), None, None, llm=ctx)


def test_replay_asks_the_llm_once_per_step_with_belief_and_goal(server) -> None:
    from app.domains import get_domain
    from app.learning.replay import replay
    from app.learning.simulate import simulate_cohort

    server.answer = answer_with(lambda agent, key: "accepted")
    cohort = simulate_cohort(get_domain("sandwich"), 1, 1, seed=1)
    result = replay(cohort, ("llm_hb",), eval_step=3, llm=_client(server))
    prompts = [r["body"]["messages"][0]["content"] for r in server.requests]
    assert len(prompts) == 3 and result["methods"]["llm_hb"]["f1"]["mean"] is not None
    goal = "Sandwich recipe goal: " + cohort_goal(cohort)
    for t, prompt in enumerate(prompts):
        assert f"Current step (Task 1, Step {t}):" in prompt and goal in prompt
        assert "Latest belief over preference before incorporating the CURRENT step:" in prompt
    assert "Step 1\n  State:" in prompts[2] and "Step 1\n" not in prompts[1]


def cohort_goal(cohort) -> str:
    from app.domains import get_domain
    from app.learning.llm import goal_text

    domain = get_domain(cohort.domain)
    return goal_text(domain, domain.initial_state(cohort.participants[0].episodes[0].initial_state))
