"""The paper's domains pass the conformance kit through the same door as a lab's (issue 22)."""

from __future__ import annotations

import pytest

from app.conformance import FAIL, parametrize_with_checks
from app.domains import DOMAINS, get_domain, paper
from app.domains.base import State


@parametrize_with_checks(["sandwich", "pizza", "block_sorting"],
                         groups=("vocabulary", "dynamics", "words"))
def test_paper_domain(check) -> None:
    check()


def test_unknown_domain_lists_the_names() -> None:
    with pytest.raises(ValueError, match="nope") as err:
        get_domain("nope")
    assert all(name in str(err.value) for name in DOMAINS)


class _Leaky:
    """Block sorting whose robot drops a block into a place the domain never declared."""

    def __init__(self, rules) -> None:
        self._rules = rules

    def __getattr__(self, name):
        return getattr(self._rules, name)

    def step(self, state, robot, human):
        after = self._rules.step(state, robot, human)
        moved = [(loc, items) for loc, items in after.locations]
        return State((*moved, ("floor", ())), after.recipe, after.name).move(
            moved[0][1][0], "floor") if moved[0][1] else after


def test_a_move_into_an_undeclared_place_fails_naming_the_state() -> None:
    from app.conformance.rules import check_dynamics, rollouts

    leaky = _Leaky(paper.BLOCK_SORTING.rules)
    runs = rollouts(leaky, seeds=(0,))
    failed = {f.check: f.detail for f in check_dynamics(leaky, runs, runs) if f.status == FAIL}
    assert "items move only between declared locations" in failed  # (and what it breaks)
    assert "the same seed gives the same trace" not in failed
    assert "'floor'" in failed["items move only between declared locations"]
    assert '"floor":[' in failed["items move only between declared locations"]  # the state
