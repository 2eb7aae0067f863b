"""Every table of the paper's appendix, transcribed independently and compared with the domains.

Line numbers are those of ``implied-paper.tex``. The preference options A–D are derived here from
their words ("x before y before z and w") by a small parser, not copied from the domain modules.
"""

from __future__ import annotations

import re
from collections import Counter
from itertools import combinations

import numpy as np
import pytest

from app.domains import get_domain
from app.domains.recipe import kind_of

SANDWICH, PIZZA, BLOCKS = get_domain("sandwich"), get_domain("pizza"), get_domain("block_sorting")

# --- ingredients and recipes ---------------------------------------------------------------------

# lines 564-568: "Bread (4): bread_slice1, ..." etc.
SANDWICH_ITEMS = {
    *(f"bread_slice{i}" for i in range(1, 5)),
    *(f"cheese{i}" for i in range(1, 5)),
    "bacon",
    "ham",
    "beef_patty",
    "tomato1",
    "tomato2",
    "cucumber1",
    "cucumber2",
    "cucumber3",
}
# lines 621-626, "Initial state k: ..." (goal classes of line 576)
SANDWICH_RECIPES = {
    "1": "2 bread, 1 cheese, 1 ham, 1 bacon, 1 tomato, 1 cucumber",
    "2": "2 bread, 2 cheese, 1 beef, 1 tomato, 1 cucumber",
    "3": "2 bread, 2 cheese, 1 ham, 1 bacon, 1 beef",
    "4": "2 bread, 2 cheese, 1 ham, 1 bacon, 1 tomato",
    "5": "2 bread, 1 cheese, 2 tomato, 1 cucumber",
    "6": "1 bread, 1 cheese, 1 ham, 1 tomato",
}
# lines 1809-1812
PIZZA_ITEMS = {
    *(f"sauce{i}" for i in range(1, 5)),
    *(f"cheese{i}" for i in range(1, 5)),
    "ham",
    "pepperoni",
    "sausage",
    "broccoli",
    "greenpepper",
    "blackolive",
    "mushroom",
    "pineapple",
}
# lines 1868-1872; practice: lines 1776-1777 ("two cheeses and two sauces")
PIZZA_RECIPES = {
    "combo": "1 cheese, 1 sauce, 1 pepperoni, 1 ham, 1 green pepper, 1 black olive",
    "hawaiian": "1 pineapple, 1 green pepper, 1 ham, 1 pepperoni, 1 cheese, 2 sauce",
    "deluxe": "1 broccoli, 1 black olive, 1 sausage, 1 pepperoni, 2 cheese, 1 sauce",
    "sausage": "2 cheese, 2 sauce, 1 sausage, 1 green pepper, 1 mushroom",
    "meat": "1 sausage, 1 ham, 1 pepperoni, 2 cheese, 2 sauce",
    "practice": "2 cheese, 2 sauce",
}


def parse_recipe(text: str) -> dict[str, int]:
    """'2 bread, 1 green pepper' -> {'bread': 2, 'greenpepper': 1} (goal-class spelling)."""
    pairs = (re.fullmatch(r"(\d) (.+)", part.strip()) for part in text.split(","))
    return {m.group(2).replace(" ", ""): int(m.group(1)) for m in pairs if m}


@pytest.mark.parametrize("which", sorted(SANDWICH_RECIPES))
def test_sandwich_initial_state_is_the_appendix_recipe_with_everything_in_storage(which):
    state = SANDWICH.initial_state(which)
    assert dict(state.recipe) == parse_recipe(SANDWICH_RECIPES[which])
    data = SANDWICH.state_to_dict(state)
    assert set(data["storage"]) == SANDWICH_ITEMS and len(data["storage"]) == 16  # line 571
    assert not (data["workspace"] or data["sandwich"] or data["robot_hand"] or data["human_hand"])


@pytest.mark.parametrize("which", sorted(PIZZA_RECIPES))
def test_pizza_initial_state_is_the_appendix_recipe_with_everything_in_storage(which):
    state = PIZZA.initial_state(which)
    assert dict(state.recipe) == parse_recipe(PIZZA_RECIPES[which])
    data = PIZZA.state_to_dict(state)
    assert set(data["storage"]) == PIZZA_ITEMS and len(data["storage"]) == 16
    assert not (data["workspace"] or data["pizza"] or data["robot_hand"] or data["human_hand"])


def test_goal_classes_count_as_the_appendix_says():
    # line 576: sandwich classes; lines 1816-1818: pizza cheese/sauce by class, the rest by type
    assert {SANDWICH.goal_class(i) for i in SANDWICH_ITEMS} == {
        "bread",
        "cheese",
        "bacon",
        "ham",
        "beef",
        "tomato",
        "cucumber",
    }
    assert {PIZZA.goal_class(i) for i in PIZZA_ITEMS} == {
        "sauce",
        "cheese",
        *(i for i in PIZZA_ITEMS if not i[-1].isdigit()),
    }
    assert Counter(kind_of(i) for i in SANDWICH.spec.catalogue) == Counter(
        kind_of(i) for i in SANDWICH_ITEMS
    )


# --- block layouts -------------------------------------------------------------------------------

# lines 734-739, "Left: ...; Mid: ...; Right: ..."
LAYOUTS = {
    "1": "Left: blue square, pink trapezoid, yellow polygon; Mid: pink square, blue polygon, "
    "yellow trapezoid; Right: yellow square, blue trapezoid, pink polygon",
    "2": "Left: blue square, pink square; Mid: blue polygon, pink polygon, yellow polygon, "
    "yellow square, pink trapezoid; Right: blue trapezoid, yellow trapezoid",
    "3": "Left: blue square, pink square, yellow square, blue polygon; Mid: pink polygon; "
    "Right: yellow polygon, pink trapezoid, blue trapezoid, yellow trapezoid",
    "4": "Left: blue square, pink trapezoid; Mid: yellow square, pink square, blue polygon; "
    "Right: yellow polygon, blue trapezoid, pink polygon, yellow trapezoid",
    "5": "Left: blue square, pink square, yellow square; Mid: blue polygon, pink polygon, "
    "yellow polygon; Right: blue trapezoid, pink trapezoid, yellow trapezoid",
    "6": "Left: blue square, blue polygon, blue trapezoid; Mid: pink square, pink polygon, "
    "pink trapezoid; Right: yellow square, yellow polygon, yellow trapezoid",
}


@pytest.mark.parametrize("which", sorted(LAYOUTS))
def test_block_initial_state_is_the_appendix_layout(which):
    expected = {"left": [], "red": [], "mid": [], "green": [], "right": []}
    for part in LAYOUTS[which].split(";"):
        region, blocks = part.split(":")
        expected[region.strip().lower()] = [b.strip().replace(" ", "_") for b in blocks.split(",")]
    data = BLOCKS.state_to_dict(BLOCKS.initial_state(which))
    assert {loc: data[loc] for loc in expected} == expected
    assert data["robot_hand"] == data["human_hand"] == []


# --- preference options from their words ---------------------------------------------------------


def ranks(words: str) -> dict[str, int]:
    """'Cheese before meat before bread and veggie' -> {cheese: 0, meat: 1, bread: 2, veggie: 2}."""
    return {
        name.strip().lower(): rank
        for rank, group in enumerate(words.split(" before "))
        for name in group.split(" and ")
    }


def ordering_weights(dom, words: str) -> np.ndarray:
    """Every pairwise order the words imply as ±1 on `x_before_y`, the rest 0, unit norm."""
    rank = ranks(words)
    w = np.zeros(len(dom.feature_names))
    for j, name in enumerate(dom.feature_names):
        x, _, y = name.partition("_before_")
        if y and x in rank and y in rank and rank[x] != rank[y]:
            w[j] = 1.0 if rank[x] < rank[y] else -1.0
    return w / np.linalg.norm(w)


# lines 611-616 (sandwich) and 1858-1863 (pizza)
ORDER_WORDS = {
    "sandwich": {
        "A": "Bread before cheese before veggie before meat",
        "B": "Bread before meat before veggie",
        "C": "Cheese before meat before bread and veggie",
        "D": "Veggie before meat",
    },
    "pizza": {
        "A": "Sauce before cheese before veggie before meat",
        "B": "Sauce before meat before veggie",
        "C": "Cheese before meat before sauce and veggie",
        "D": "Veggie before meat",
    },
}


@pytest.mark.parametrize(
    ("name", "option"), [(n, o) for n, opts in ORDER_WORDS.items() for o in opts]
)
def test_ordering_options_are_the_pairwise_orders_their_words_imply(name, option):
    dom = get_domain(name)
    words = ORDER_WORDS[name][option]
    assert dom.preference_descriptions[option] == words
    np.testing.assert_allclose(dom.preference_options[option], ordering_weights(dom, words))


def test_ordering_parser_covers_every_pair_of_a_total_order():
    rank = ranks("Bread before cheese before veggie before meat")
    assert len([p for p in combinations(rank, 2) if rank[p[0]] != rank[p[1]]]) == 6


def size_weights(dom, more_than: int | None, at_most: int | None) -> np.ndarray:
    """le_k −1 where 'size > more_than' rules size ≤ k out, +1 where 'size ≤ at_most' implies it."""
    w = np.zeros(len(dom.feature_names))
    for j, name in enumerate(dom.feature_names):
        if name.startswith("workspace_size_le"):
            k = int(name.removeprefix("workspace_size_le"))
            if more_than is not None and k <= more_than:
                w[j] = -1.0
            if at_most is not None and k >= at_most:
                w[j] = 1.0
    return w / np.linalg.norm(w)


@pytest.mark.parametrize("name", ["sandwich", "pizza"])
def test_workspace_options_are_the_sizes_their_words_imply(name):
    dom = get_domain(name)
    # E "Prefer more than two ingredients ...", F "Prefer at most two ingredients ..."
    assert dom.preference_descriptions["E"].startswith("Prefer more than two ingredients")
    assert dom.preference_descriptions["F"].startswith("Prefer at most two ingredients")
    np.testing.assert_allclose(dom.preference_options["E"], size_weights(dom, 2, None))
    np.testing.assert_allclose(dom.preference_options["F"], size_weights(dom, None, 2))


# lines 724-729: +1 = red bin, −1 = green bin (line 714), 0 = either
BLOCK_WORDS = {
    "A": ({"blue": 1, "yellow": 1, "pink": -1}, None),
    "B": ({"blue": -1, "yellow": -1, "pink": 1}, None),
    "C": (None, {"square": 1, "polygon": 1, "trapezoid": -1}),
    "D": (None, {"square": -1, "polygon": -1, "trapezoid": 1}),
    "E": ({"blue_square": 1, "pink_polygon": -1, "yellow_trapezoid": -1}, "single"),
    "F": ({"blue_polygon": -1, "pink_trapezoid": 1, "yellow_square": 1}, "single"),
}


@pytest.mark.parametrize("option", sorted(BLOCK_WORDS))
def test_block_options_are_the_bins_their_words_say(option):
    by_colour, by_shape = BLOCK_WORDS[option]
    w = np.zeros(9)
    for j, block in enumerate(BLOCKS.feature_names):
        colour, shape = block.split("_")
        if by_shape == "single":
            w[j] = by_colour.get(block, 0)
        elif by_colour is not None:
            w[j] = by_colour[colour]
        else:
            w[j] = by_shape[shape]
    np.testing.assert_allclose(BLOCKS.preference_options[option], w / np.linalg.norm(w))
