"""Options from a domain state: keys, rewards, features, collapsed keys, round trip."""

from __future__ import annotations

import numpy as np
import pytest

from app.learning.evidence import Options, match_key, options_for
from tests.learning.toy import DOMAIN as TOY


def test_options_for_reads_the_domain() -> None:
    state = TOY.initial_state("1")
    o = options_for(TOY, state, "robot", 0, "PICK b storage", False, {"WAIT": True})
    assert o.keys == ("PICK a storage", "PICK b storage", "PICK c storage", "WAIT")
    assert o.modality == "explicit" and o.chosen_key == "PICK b storage" and o.direct is False
    np.testing.assert_allclose(o.r_goal, [0.7, 0.7, 0.7, -0.3])
    np.testing.assert_allclose(o.phi[1], [0.0, 1.0, 0.0])
    assert o.unchosen == ("PICK a storage", "PICK c storage", "WAIT")
    human = options_for(TOY, state, "human", 0, "WAIT", None)
    assert human.modality == "implicit" and human.direct is True


def test_illegal_action_lists_the_legal_ones() -> None:
    with pytest.raises(ValueError, match=r"illegal action 'PICK z storage'; legal: \["):
        options_for(TOY, TOY.initial_state("1"), "robot", 0, "PICK z storage", True)


def test_instance_key_matches_its_collapsed_kind() -> None:
    keys = ("PICK cheese storage", "PICK cheese3 workspace", "WAIT")
    assert match_key(keys, "PICK cheese1 storage") == 0
    assert match_key(keys, "PICK cheese3 workspace") == 1


def test_round_trip_and_immutability() -> None:
    o = options_for(TOY, TOY.initial_state("2"), "robot", 3, "WAIT", True, {"PICK a storage": True})
    again = Options.from_dict(o.to_dict())
    assert again == o
    with pytest.raises(ValueError):
        o.phi[0, 0] = 5.0
