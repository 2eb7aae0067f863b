"""Domain plugins from entry points (issue 22): discovery, conflicts, failures, pilots, layers."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import pytest

from app.domains import DomainError, MissingLayer, get_plugin, paper, use_registry
from app.domains.base import State
from app.domains.registry import Registration, Registry

PAPER = Registration("sandwich", "app.domains.paper:SANDWICH", "implied-study", "0.1.0")
RULES_ONLY = replace(paper.PIZZA, words=None, scene=None)
STUDY = (Path(__file__).parents[2] / "studies" / "study_b.toml").read_text()  # pizza only


@pytest.fixture
def broken_module(tmp_path, monkeypatch):
    """A plugin module that fails to import, on sys.path as ``broken_domain``."""
    (tmp_path / "broken_domain.py").write_text("raise RuntimeError('scene file missing')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "broken_domain:PLUGIN"
    sys.modules.pop("broken_domain", None)


def test_the_paper_domains_are_declared_by_the_platforms_distribution():
    plugin = get_plugin("sandwich")
    assert plugin.distribution == "implied-study" and plugin.source == "app.domains.paper:SANDWICH"
    assert plugin.layers == ("rules", "words", "scene", "humans", "prompts")
    assert get_plugin("pizza").layers == ("rules", "words", "scene")


def test_two_distributions_claiming_one_id_is_an_error_naming_both():
    reg = Registry([PAPER, Registration("sandwich", "lab_pkg:PLUGIN", "lab-pkg", "2.0"),
                    Registration("pizza", "app.domains.paper:PIZZA", "implied-study", "0.1.0")])
    with pytest.raises(DomainError, match="declared twice") as err:
        reg.get("sandwich")
    assert "implied-study==0.1.0" in str(err.value) and "lab-pkg==2.0" in str(err.value)
    assert reg.get("pizza").id == "pizza"  # the other domains keep working


def test_a_plugin_that_fails_to_import_reports_its_traceback_and_spares_the_others(
        broken_module):
    reg = Registry([PAPER, Registration("broken", broken_module, "lab-pkg", "1.0")])
    with pytest.raises(DomainError) as err:
        reg.get("broken")
    text = str(err.value)
    assert "failed to load" in text and "Traceback" in text and "scene file missing" in text
    assert reg.get("sandwich").id == "sandwich"
    assert set(reg.failures()) == {"broken"}


def test_an_entry_point_must_load_a_plugin_of_its_own_id():
    reg = Registry([Registration("salad", "app.domains.paper:SANDWICH", "lab-pkg", "1.0")])
    with pytest.raises(DomainError, match="rules.NAME is 'sandwich'"):
        reg.get("salad")
    reg = Registry([Registration("x", "app.domains.sandwich:DOMAIN", "lab-pkg", "1.0")])
    with pytest.raises(DomainError, match="not an app.domains.plugin.DomainPlugin"):
        reg.get("x")


def test_a_pilot_named_module_attr_is_recorded_as_unpackaged():
    reg = Registry([])
    plugin = reg.get("tests.domains.test_registry:RULES_ONLY")
    assert plugin.distribution == "" and plugin.id == "pizza"
    assert reg.get("pizza") is plugin  # later lookups by id find it
    with pytest.raises(DomainError, match="expected 'module:attr'"):
        reg.get("nothing:")


def test_unknown_ids_list_the_installed_ones():
    with pytest.raises(ValueError, match="unknown domain 'chess'; installed: block_sorting"):
        get_plugin("chess")


def test_a_missing_layer_is_one_message_naming_it():
    with pytest.raises(MissingLayer, match="has no 'words' layer") as err:
        RULES_ONLY.require("rules", "words", "scene", why="serving participants")
    assert "provides: rules" in str(err.value)


def test_a_study_on_a_domain_without_words_is_refused_at_load():
    from app.study.config import check_domains, parse_study

    previous = use_registry(Registry([Registration(
        "pizza", "tests.domains.test_registry:RULES_ONLY", "lab-pkg", "1.0")]))
    try:
        config = parse_study(STUDY)
        with pytest.raises(MissingLayer, match="'pizza' has no 'words' layer"):
            check_domains(config)
    finally:
        use_registry(previous)


def test_a_missing_name_is_found_at_load_not_at_the_first_page():
    from app.domains.names import DomainNames
    from app.study.config import check_domains, parse_study

    names = paper.PIZZA.words.names
    kinds = {k: v for k, v in names.kinds.items() if k != "ham"}
    words = replace(paper.PIZZA.words, names=replace(names, kinds=kinds))
    assert isinstance(words.names, DomainNames)
    global NAMELESS
    NAMELESS = replace(paper.PIZZA, words=words)
    previous = use_registry(Registry([Registration(
        "pizza", "tests.domains.test_registry:NAMELESS", "lab-pkg", "1.0")]))
    try:
        with pytest.raises(ValueError, match="names no item kind ham"):
            check_domains(parse_study(STUDY))
    finally:
        use_registry(previous)


def test_moving_into_an_unknown_location_is_refused():
    state = State((("left", ("a",)), ("right", ())))
    assert state.move("a", "right").items("right") == ("a",)
    with pytest.raises(KeyError, match="unknown location 'rihgt'; locations: left, right"):
        state.move("a", "rihgt")


def test_humans_and_llm_say_what_to_pass_for_a_domain_without_the_layer():
    from app.learning.humans import human_model
    from app.learning.prompts import build_prompt

    with pytest.raises(ValueError, match="pass --human-model boltzmann"):
        human_model("random_utility", "pizza")
    assert human_model("boltzmann", "pizza")["model"] == "boltzmann"
    with pytest.raises(ValueError, match="no LLM prompt for domain 'pizza'"):
        build_prompt("pizza", "llm", None)  # type: ignore[arg-type]


def test_implied_domains_lists_id_version_distribution_and_layers(capsys):
    from app.cli import main

    assert main(["domains"]) == 0
    out = capsys.readouterr().out
    assert "sandwich         1        implied-study==0.1.0" in out
    assert "rules, words, scene, humans, prompts" in out


NAMELESS = None
