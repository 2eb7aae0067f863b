"""The example domain package (examples/toolbox_domain, installed by scripts/setup.sh --test):
it passes check-domain with --render --clips --bots 2, and each way of breaking it on purpose
gives one clear message at load or from check-domain while the other studies keep serving."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from app.conformance import FAIL
from app.domains import MissingLayer, get_plugin, use_registry
from app.domains.base import State
from app.domains.registry import Registration, Registry
from tests.bots import Bot, start, submit

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_STUDY = ROOT / "examples" / "toolbox_domain" / "studies" / "toolbox.toml"
PAPER_STUDY = ROOT / "tests" / "server" / "studies" / "test_a.toml"


def toolbox():
    try:
        return get_plugin("toolbox")
    except ValueError as error:
        pytest.fail(f"the example domain is not installed ({error}); run scripts/setup.sh --test")


def test_the_example_passes_check_domain_with_render_clips_and_two_bots(tmp_path, capsys):
    from app.cli import main

    out = tmp_path / "toolbox.json"
    code = main(["check-domain", "toolbox", "--render", "--clips", "--bots", "2",
                 "--json", str(out)])
    report = json.loads(out.read_text())
    assert code == 0, capsys.readouterr().out
    assert report["ok"] and report["info"]["distribution"] == "implied-toolbox==0.1.0"
    groups = {f["group"] for f in report["findings"]}
    assert groups == {"vocabulary", "dynamics", "words", "learner", "scene", "motion", "flow"}
    assert all(f["status"] == "PASS" for f in report["findings"])


class _Stray:
    """Toolbox rules whose robot drops what it puts on the tray onto the floor."""

    def __init__(self, rules) -> None:
        self._rules = rules

    def __getattr__(self, name):
        return getattr(self._rules, name)

    def step_outcome(self, state, robot, human):
        after, blocked = self._rules.step_outcome(state, robot, human)
        if str(robot).startswith("PUT") and str(robot).endswith("tray") and not blocked:
            item = str(robot).split()[1]
            after = State((*after.locations, ("floor", ())), name=after.name).move(item, "floor")
        return after, blocked

    def step(self, state, robot, human):
        return self.step_outcome(state, robot, human)[0]


def test_a_move_into_an_unknown_place_is_one_check_domain_failure():
    from app.conformance.rules import check_dynamics, rollouts

    rules = _Stray(toolbox().rules)
    runs = rollouts(rules, seeds=(0,))
    failed = {f.check: f.detail for f in check_dynamics(rules, runs, runs) if f.status == FAIL}
    assert "'floor'" in failed["items move only between declared locations"]


class _Handed(_Stray):
    """Toolbox rules that declare a robot hand the states do not have."""

    hands = {"robot": "gripper", "human": "human_hand"}

    def step_outcome(self, state, robot, human):
        return self._rules.step_outcome(state, robot, human)


class _Snatch(_Stray):
    """Toolbox rules whose robot gets a bench tool into its hand while it WAITs."""

    def step_outcome(self, state, robot, human):
        after, blocked = self._rules.step_outcome(state, robot, human)
        if str(robot) == "WAIT" and after.items("bench") and not after.items("robot_hand"):
            after = after.move(after.items("bench")[0], "robot_hand")
        return after, blocked


def test_hands_are_declared_locations_entered_only_by_the_agents_moves():
    from app.conformance.rules import check_dynamics, rollouts
    from app.domains import DEFAULT_HANDS, hands_of

    assert hands_of(toolbox().rules) == dict(DEFAULT_HANDS)  # the example declares the default
    assert hands_of(object()) == dict(DEFAULT_HANDS)  # rules that declare none: the convention
    hands = "the hands (rules.hands) are two of the declared locations"
    entered = "items enter a hand only through the agents' own moves"
    good = toolbox().rules
    runs = rollouts(good, seeds=(0,))
    passed = {f.check for f in check_dynamics(good, runs, runs) if f.status == "PASS"}
    assert {hands, entered} <= passed
    rules = _Handed(good)
    failed = {f.check: f.detail for f in check_dynamics(rules, runs, runs) if f.status == FAIL}
    assert "'gripper'" in failed[hands]
    rules = _Snatch(good)
    runs = rollouts(rules, seeds=(0,))
    failed = {f.check: f.detail for f in check_dynamics(rules, runs, runs) if f.status == FAIL}
    assert "robot's hand 'robot_hand' on (WAIT," in failed[entered]


def test_a_changed_reward_changes_the_behaviour_fingerprint_only():
    from app.domains.fingerprint import compare, fingerprint

    plugin = toolbox()

    class Greedier:
        def __init__(self, rules) -> None:
            self._rules = rules

        def __getattr__(self, name):
            return getattr(self._rules, name)

        def goal_reward(self, state, agent, action):
            return self._rules.goal_reward(state, agent, action) + 0.5

    changed = replace(plugin, rules=Greedier(plugin.rules))
    before, after = fingerprint(plugin), fingerprint(changed)
    assert before["behaviour"] != after["behaviour"]
    assert (before["scene"], before["words"]) == (after["scene"], after["words"])
    assert compare(before, changed) == [f"behaviour: recorded {before['behaviour']!r}, "
                                        f"installed {after['behaviour']!r}"]
    assert compare(before, plugin) == []


NO_SCENE = None
NAMELESS = None


def _registry(broken: str) -> Registry:
    paper = [Registration(d, f"app.domains.paper:{d.upper()}", "implied-study", "0.1.0")
             for d in ("sandwich", "block_sorting")]
    return Registry([*paper, Registration("toolbox", f"{__name__}:{broken}", "lab", "0")])


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)  # about loading, not the database
@pytest.mark.parametrize(("broken", "message"), [
    ("NO_SCENE", "domain 'toolbox' has no 'scene' layer (serving participants)"),
    ("NAMELESS", "domain 'toolbox': its words layer names no item kind hammer"),
])
def test_a_broken_example_is_refused_at_load_and_the_others_keep_serving_pictures(
        broken, message, db_url, tmp_path, caplog):
    from app.study.config import check_study, load_study_file
    from tests.conftest import TestClient, make_settings

    global NO_SCENE, NAMELESS
    plugin = toolbox()
    NO_SCENE = replace(plugin, scene=None)
    names = plugin.words.names
    NAMELESS = replace(plugin, words=replace(plugin.words, names=replace(
        names, kinds={k: v for k, v in names.kinds.items() if k != "hammer"})))
    previous = use_registry(_registry(broken))
    try:
        with pytest.raises(ValueError) as err:  # the experimenter's check: one message
            check_study(load_study_file(EXAMPLE_STUDY)[0])
        assert message in str(err.value)
        if broken == "NO_SCENE":
            assert isinstance(err.value, MissingLayer)
        from app.main import create_app

        settings = make_settings(db_url, tmp_path, studies=[PAPER_STUDY, EXAMPLE_STUDY])
        with TestClient(create_app(settings)) as client:
            assert set(client.app.state.studies) == {"test_a"}
            assert f"study toolbox ({EXAMPLE_STUDY}) refused: " in caplog.text
            refused = client.post("/api/v1/studies/toolbox/sessions", json={"recruitment": {}})
            assert refused.status_code == 404
            token, page = start(client, "test_a")
            bot = Bot(np.random.default_rng(1))
            for _ in range(20):
                if page["kind"] == "action":
                    break
                page = submit(client, token, page, bot.answer(page)).json()
            picture = client.get(page["context"]["image_url"])
            assert picture.status_code == 200 and picture.headers["content-type"] == "image/jpeg"
    finally:
        use_registry(previous)
