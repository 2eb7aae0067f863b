"""The preference page's definitions (issue 23 item 3): "before" and the places the options name."""

from __future__ import annotations

from app.domains import get_domain
from app.study.glossary import preference_notes


def notes_of(domain: str) -> list[str]:
    return preference_notes(domain, list(get_domain(domain).preference_descriptions.values()))


def test_recipe_options_define_before_and_the_workspace():
    sandwich = notes_of("sandwich")
    assert sandwich[0] == ("“Bread before cheese” means every bread item goes on the sandwich "
                           "before the first cheese item does, not just one of them.")
    assert sandwich[1].startswith("“The workspace” is the shared workspace between the storage "
                                  "shelf and you")
    pizza = notes_of("pizza")
    assert "goes on the pizza" in pizza[0]
    assert pizza[1].startswith("“The workspace/on-pizza area” is the shared workspace")


def test_sorting_options_say_to_red_is_the_red_bin_and_who_reaches_it():
    (note,) = notes_of("block_sorting")
    assert "“To red” means into the red bin" in note and "robot reaches only the red bin" in note


def test_words_not_used_get_no_note():
    assert preference_notes("sandwich", ["Option A words"]) == []
