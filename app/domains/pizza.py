"""Pizza making (appendix "Pizza-Making Task Specification"): 16 ingredients, named pizzas.

The robot stages ingredients from ``storage`` in the 4-slot ``workspace``; the human picks them and
``PLACE``s them on the ``pizza``. Everything but these tables is shared with the sandwich in
`app.domains.recipe`; choices where the paper is silent are listed in docs/domains.md ("Pizza").
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from app.domains.names import DomainNames, recipe_places
from app.domains.recipe import RecipeDomain, RecipeSpec

__all__ = ["DOMAIN", "NAMES", "PRACTICE_PREFERENCE", "SPEC"]

# The appendix's ingredient listing: sauce, cheese, meat, veggie.
CATALOGUE = (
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
)
# Cheese and sauce count by class; meat and veggie by their specific type (appendix).
GOAL_CLASS = {kind: kind for kind in ("sauce", "cheese", *CATALOGUE[8:])}
CLASS_TYPE = {
    "sauce": "sauce",
    "cheese": "cheese",
    **{meat: "meat" for meat in ("ham", "pepperoni", "sausage")},
    **{veg: "veggie" for veg in ("broccoli", "greenpepper", "blackolive", "mushroom", "pineapple")},
}
# w's ordering dimensions, the paper's order: cheese_before_sauce, ..., meat_before_veggie.
ORDER_PAIRS = (
    ("cheese", "sauce"),
    ("cheese", "meat"),
    ("cheese", "veggie"),
    ("sauce", "meat"),
    ("sauce", "veggie"),
    ("meat", "veggie"),
)
CLASS_WORDS = {
    "cheese": ("cheese", "cheeses"),
    "sauce": ("sauce", "sauces"),
    "ham": ("ham", "hams"),
    "pepperoni": ("pepperoni", "pepperonis"),
    "sausage": ("sausage", "sausages"),
    "broccoli": ("broccoli", "broccolis"),
    "greenpepper": ("green pepper", "green peppers"),
    "blackolive": ("black olive", "black olives"),
    "mushroom": ("mushroom", "mushrooms"),
    "pineapple": ("pineapple", "pineapples"),
}

# Appendix "Reward function" cases (the step cost −0.3 is added to each, spec-notes).
ROBOT_REWARDS = {
    "pick_needed_storage": 2.0,  # picking a still-needed target from storage
    "put_needed_workspace": 3.0,  # placing it from storage into the workspace
    "pick_needed_workspace": -2.0,  # picking a needed target already in the workspace
    "pick_needed_workspace_full": 0.5,  # ... when the shared capacity is full
    "pick_storage_full": -5.0,  # picking from storage when the shared capacity is full
    "put_needed_storage": -1.0,  # moving a needed target back to storage
    "cycle_workspace": -4.0,  # cycling a target from the workspace back to the workspace
    "satisfied_away": -3.0,  # acting on an already-satisfied target (away from the task area)
    "satisfied_toward": -5.0,  # ... towards it
    "clear_satisfied_full": 1.0,  # clearing an already-used item from a full workspace
    "nontarget_away": -2.0,  # acting on a non-target ingredient (away)
    "nontarget_toward": -10.0,  # ... towards the task area
    "wait_holding": -5.0,  # waiting while holding an ingredient
    "wait_needed_unavailable": -5.0,  # waiting while a needed target is unavailable to the human
    "wait": 0.0,
}
HUMAN_REWARDS = {
    "pick_needed": 2.0,  # picking a still-needed target from the workspace
    "put_needed_product": 3.0,  # placing it on the pizza
    "satisfied_toward": -5.0,  # picking or placing an already-satisfied target
    "nontarget_toward": -10.0,  # acting on a non-target ingredient
    "put_empty_product": -2.0,  # placing without holding (never offered)
    "wait": 0.0,
}

RECIPES = {
    "combo": (
        ("cheese", 1),
        ("sauce", 1),
        ("ham", 1),
        ("pepperoni", 1),
        ("greenpepper", 1),
        ("blackolive", 1),
    ),
    "hawaiian": (
        ("cheese", 1),
        ("sauce", 2),
        ("ham", 1),
        ("pepperoni", 1),
        ("greenpepper", 1),
        ("pineapple", 1),
    ),
    "deluxe": (
        ("cheese", 2),
        ("sauce", 1),
        ("pepperoni", 1),
        ("sausage", 1),
        ("broccoli", 1),
        ("blackolive", 1),
    ),
    "sausage": (
        ("cheese", 2),
        ("sauce", 2),
        ("sausage", 1),
        ("greenpepper", 1),
        ("mushroom", 1),
    ),
    "meat": (("cheese", 2), ("sauce", 2), ("ham", 1), ("pepperoni", 1), ("sausage", 1)),
    "practice": (("cheese", 2), ("sauce", 2)),  # appendix "Study Setup and Procedure"
}

DESCRIPTIONS = {
    "A": "Sauce before cheese before veggie before meat",
    "B": "Sauce before meat before veggie",
    "C": "Cheese before meat before sauce and veggie",
    "D": "Veggie before meat",
    "E": "Prefer more than two ingredients in the workspace/on-pizza area",
    "F": "Prefer at most two ingredients in the workspace/on-pizza area",
}
# Every pairwise ordering each option's words imply (+1 = x before y); the rest are 0.
OPTION_SIGNS = {
    "A": {  # sauce < cheese < veggie < meat
        "cheese_before_sauce": -1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
        "sauce_before_meat": 1,
        "sauce_before_veggie": 1,
        "meat_before_veggie": -1,
    },
    "B": {"sauce_before_meat": 1, "sauce_before_veggie": 1, "meat_before_veggie": 1},
    "C": {  # cheese < meat < {sauce, veggie}; sauce vs veggie unordered
        "cheese_before_sauce": 1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
        "sauce_before_meat": -1,
        "meat_before_veggie": 1,
    },
    "D": {"meat_before_veggie": -1},
    "E": {"workspace_size_le1": -1, "workspace_size_le2": -1},
    "F": {"workspace_size_le2": 1},
}

SPEC = RecipeSpec(
    name="pizza",
    version="1",
    product="pizza",
    catalogue=CATALOGUE,
    goal_class=GOAL_CLASS,
    class_type=CLASS_TYPE,
    order_pairs=ORDER_PAIRS,
    thresholds=(1, 2),
    human_put="PLACE",
    human_returns=False,
    robot_rewards=ROBOT_REWARDS,
    human_rewards=HUMAN_REWARDS,
    recipes=RECIPES,
    option_signs=OPTION_SIGNS,
    descriptions=DESCRIPTIONS,
    class_words=CLASS_WORDS,
)

DOMAIN = RecipeDomain(SPEC)

# What a participant reads (app.domains.names): item kinds (singular, plural) and places.
NAMES = DomainNames(
    kinds=MappingProxyType({
        "sauce": ("sauce", "sauces"),
        "cheese": ("cheese", "cheeses"),
        "ham": ("ham", "ham"),
        "pepperoni": ("pepperoni", "pepperoni"),
        "sausage": ("sausage", "sausages"),
        "broccoli": ("broccoli", "broccoli"),
        "greenpepper": ("green pepper", "green peppers"),
        "blackolive": ("black olive", "black olives"),
        "mushroom": ("mushroom", "mushrooms"),
        "pineapple": ("pineapple", "pineapple"),
    }),
    places=MappingProxyType(recipe_places("pizza", "pizza")),
    product="pizza",
    describe_order=("storage", "workspace", "pizza", "robot_hand", "human_hand"),
    capacity=MappingProxyType({"workspace": 4}),
    counted=frozenset({"sauce", "cheese"}),
)
# The practice pizza's fixed preference, "cheese before sauce" (appendix), for fitting β̂.
PRACTICE_PREFERENCE: np.ndarray = DOMAIN.weights({"cheese_before_sauce": 1})
