"""The offline evaluation's LLM methods end to end, against a local OpenAI-compatible server."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from http.server import ThreadingHTTPServer

import numpy as np
import pytest

from app.evaluation.report import write_report
from app.evaluation.run import evaluate
from app.learning.learner import LearnerConfig
from app.learning.llm import LLMClient
from tests.evaluation.cohort import cohort
from tests.learning.fake_openai import answer_with, base_url, serving, shape_of

FAST = LearnerConfig(max_iteration=30)
TASK = "block_sorting"


@pytest.fixture
def server() -> Iterator[ThreadingHTTPServer]:
    with serving(answer_with(lambda agent, key: "accepted")) as httpd:
        yield httpd


def _prompts(httpd: ThreadingHTTPServer) -> list[str]:
    return [r["body"]["messages"][0]["content"] for r in httpd.requests]  # type: ignore[attr-defined]


def _run(httpd: ThreadingHTTPServer, methods: tuple[str, ...]):
    traces = cohort(3, episodes=("1",), max_steps=3)
    client = LLMClient(base_url(httpd), "test-model", timeout=5)
    result = evaluate(traces, methods=methods, base=FAST, variants=("both",), progress=False,
                      llm=client, horizon="eval")
    return traces, result


def test_llm_hb_rows_are_finite_and_prompts_follow_the_paper(server, tmp_path) -> None:
    traces, result = _run(server, ("fixed", "llm_hb"))
    paths = write_report(result, tmp_path)
    row = json.loads(paths["json"].read_text())["tables"]["both"][TASK]["rows"]["llm_hb"]
    assert np.isfinite(row["f1"]["mean"]) and np.isfinite(row["l2"]["mean"])
    assert 0.0 <= row["conflict"]["mean"] <= 1.0 and row["llm_fallbacks"] == 0
    assert "llm_hb" in paths["html"].read_text().lower()
    # one call per step of every participant (past steps are remembered, not re-asked)
    prompts = _prompts(server)
    step = result.eval_steps[TASK]
    assert len(prompts) == len(traces) * (step + 1)
    # the last prompt of the first participant: current step's unchosen actions, history, belief
    first = traces[0]
    robot, human = first.history[2 * step], first.history[2 * step + 1]
    last = prompts[step]
    assert f"Current step (Task 1, Step {step}):" in last
    assert "Latest belief over preference before incorporating the CURRENT step:" in last
    assert re.search(r"\bStep 0\n  State:", last)
    shape = shape_of(last)
    assert sorted(shape["Robot"]) == sorted(robot.unchosen)
    assert sorted(shape["Human"]) == sorted(human.unchosen)
    # a model accepting every alternative differs from the fixed rule somewhere
    curves = result.curves_for(TASK, "both", "llm_hb")
    assert all(all(lab.values()) for c in curves for lab in c.labels)
    fixed = result.curves_for(TASK, "both", "fixed")
    assert any(not all(lab.values()) for c in fixed for lab in c.labels)


def test_reduced_llm_prompt_has_no_history_or_belief(server) -> None:
    _, result = _run(server, ("llm",))
    assert np.isfinite(result.tables["both"][TASK]["rows"]["llm"]["l2"]["mean"])
    for prompt in _prompts(server):
        assert "Current step (Task 1, Step" in prompt
        assert "Latest belief" not in prompt and "Step 0\n  State:" not in prompt


def test_invalid_json_falls_back_to_the_fixed_rule_and_is_recorded(server, tmp_path) -> None:
    server.answer = lambda prompt: "Sure! Robot: accepted"  # type: ignore[attr-defined]
    _, result = _run(server, ("fixed", "llm_h"))
    llm = result.curves_for(TASK, "both", "llm_h")
    fixed = result.curves_for(TASK, "both", "fixed")
    for a, b in zip(llm, fixed, strict=True):
        assert a.labels == b.labels
        np.testing.assert_allclose(a.f1, b.f1)
        assert a.fallbacks and all(f["reason"].startswith("invalid JSON") for f in a.fallbacks)
        assert not b.fallbacks
    row = result.tables["both"][TASK]["rows"]["llm_h"]
    assert row["llm_fallbacks"] == sum(len(c.fallbacks) for c in llm) > 0
    data = json.loads(write_report(result, tmp_path)["json"].read_text())
    assert any(c["llm_fallbacks"] for c in data["curves"] if c["method"] == "llm_h")


def test_cli_reads_the_endpoint_from_settings(server, monkeypatch) -> None:
    from app.commands import evaluate as command

    monkeypatch.setenv("IMPLIED_LLM_BASE_URL", base_url(server))
    monkeypatch.setenv("IMPLIED_LLM_MODEL", "env-model")
    client = command._llm(("fixed", "llm_b"))
    assert client.base_url == base_url(server) and client.model == "env-model"
    assert command._llm(("fixed",)) is None
    monkeypatch.setenv("IMPLIED_LLM_BASE_URL", "")
    with pytest.raises(ValueError, match="IMPLIED_LLM_BASE_URL"):
        command._llm(("llm",))


def test_sandwich_prompts_carry_each_episodes_recipe_goal(server) -> None:
    from app.domains import get_domain
    from app.evaluation.curves import replay
    from app.evaluation.sources import from_cohort
    from app.learning.llm import goal_text
    from app.learning.simulate import simulate_cohort

    dom = get_domain("sandwich")
    sim = simulate_cohort(dom, 1, 1, seed=1)
    (trace,) = from_cohort(sim)
    episode = sim.participants[0].episodes[0]
    assert trace.goals == (goal_text(dom, dom.initial_state(episode.initial_state)),)
    client = LLMClient(base_url(server), "test-model", timeout=5)
    curve = replay(trace, LearnerConfig(max_iteration=30, implication="llm_b"), max_step=2,
                   llm=client)
    prompts = _prompts(server)
    assert len(prompts) == 3 and np.isfinite(curve.l2).all()
    assert all(trace.goals[0] in p and "Latest belief" in p for p in prompts)


def test_recorded_traces_get_the_goals_of_their_stepped_episodes_in_order() -> None:
    from app.domains import get_domain
    from app.evaluation.sources import with_goals
    from app.evaluation.traces import Trace
    from app.learning.llm import goal_text

    dom = get_domain("sandwich")
    state = {w: dom.state_to_dict(dom.initial_state(w)) for w in ("1", "2", "3")}

    def episode(eid: int, index: int, which: str, practice: bool = False) -> dict:
        return {"episode_id": eid, "session_id": 7, "block_index": 1, "episode_index": index,
                "practice": practice, "initial_state": state[which]}

    tables = {
        "episodes": [episode(12, 1, "3"), episode(11, 0, "2"), episode(10, 0, "1", True),
                     episode(13, 2, "1")],  # 10: practice, 13: no steps recorded
        "steps": [{"episode_id": e} for e in (10, 11, 12)],
    }
    trace = Trace("p", "sandwich", np.ones(2), (), (), live={"session_id": 7, "block_index": 1})
    (out,) = with_goals([trace], tables)
    assert out.goals == tuple(goal_text(dom, dom.initial_state(w)) for w in ("2", "3"))
    assert out.goals[0] != out.goals[1]
