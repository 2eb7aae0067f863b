"""Sandwich making (appendix "Sandwich-Making Task"): 16 ingredients, six target recipes.

The robot stages ingredients from ``storage`` in the 4-slot ``workspace``; the human builds the
``sandwich`` from the workspace. Everything but these tables is shared with pizza in
`app.domains.recipe`; choices where the paper is silent are listed in docs/domains.md ("Sandwich").
"""

from __future__ import annotations

from types import MappingProxyType

from app.domains.names import DomainNames, recipe_places
from app.domains.plugin import HumanPresets
from app.domains.recipe import RecipeDomain, RecipeSpec

__all__ = ["DOMAIN", "HUMANS", "NAMES", "SPEC"]

# The order the paper's prompts list actions in (Task 2, step 4: meat, bread, cheese, veggie).
CATALOGUE = (
    "bacon",
    "ham",
    "beef_patty",
    *(f"bread_slice{i}" for i in range(1, 5)),
    *(f"cheese{i}" for i in range(1, 5)),
    "tomato1",
    "tomato2",
    *(f"cucumber{i}" for i in range(1, 4)),
)
# Ingredient kind -> goal class (appendix: bread, cheese, bacon, ham, beef, tomato, cucumber).
GOAL_CLASS = {
    "bacon": "bacon",
    "ham": "ham",
    "beef_patty": "beef",
    "bread_slice": "bread",
    "cheese": "cheese",
    "tomato": "tomato",
    "cucumber": "cucumber",
}
CLASS_TYPE = {
    "bread": "bread",
    "cheese": "cheese",
    "bacon": "meat",
    "ham": "meat",
    "beef": "meat",
    "tomato": "veggie",
    "cucumber": "veggie",
}
# w's ordering dimensions, the paper's order: cheese_before_bread, ..., meat_before_veggie.
ORDER_PAIRS = (
    ("cheese", "bread"),
    ("cheese", "meat"),
    ("cheese", "veggie"),
    ("bread", "meat"),
    ("bread", "veggie"),
    ("meat", "veggie"),
)
# Goal-class words in the order the prompts print a recipe ("1 cheese, 2 breads, 1 bacon, ...").
CLASS_WORDS = {
    "cheese": ("cheese", "cheeses"),
    "bread": ("bread", "breads"),
    "bacon": ("bacon", "bacons"),
    "ham": ("ham", "hams"),
    "beef": ("beef patty", "beef patties"),
    "tomato": ("tomato", "tomatoes"),
    "cucumber": ("cucumber", "cucumbers"),
}

# Appendix "Reward function" cases (the step cost −0.3 is added to each, spec-notes).
ROBOT_REWARDS = {
    "pick_needed_storage": 2.0,  # picking a needed target from storage
    "put_needed_workspace": 3.0,  # placing a needed target from storage into the workspace
    "pick_needed_workspace": -2.0,  # picking a needed ingredient already in the workspace
    "pick_needed_workspace_full": -0.1,  # ... while the workspace is full
    "put_needed_storage": -1.0,  # returning a needed target to storage
    "cycle_workspace": -4.0,  # cycling a workspace item back to the workspace
    "satisfied_away": -3.0,  # already-satisfied target moved away from the task area
    "satisfied_toward": -5.0,  # ... towards it
    "nontarget_away": -2.0,  # non-target moved away from the task area
    "nontarget_toward": -10.0,  # ... towards it
    "wait_holding": -5.0,  # waiting while holding an ingredient
    "wait_needed_unavailable": -5.0,  # waiting while a needed target is unavailable to the human
    "wait": 0.0,
}
HUMAN_REWARDS = {
    "pick_needed": 2.0,  # picking a still-needed target from the workspace
    "put_needed_product": 3.0,  # placing it on the sandwich
    "put_needed_workspace": -1.0,  # returning a needed target to the workspace
    "satisfied_away": -3.0,  # returning an already-satisfied target to the workspace
    "satisfied_toward": -5.0,  # picking or placing an already-satisfied target
    "nontarget_away": -2.0,  # returning a non-target to the workspace
    "nontarget_toward": -10.0,  # picking or placing a non-target
    "put_empty_workspace": -1.0,  # placing without holding (never offered)
    "put_empty_product": -2.0,
    "wait": 0.0,
}

# Initial states 1..6: target recipes (appendix), in CLASS_WORDS order.
RECIPES = {
    "1": (("cheese", 1), ("bread", 2), ("bacon", 1), ("ham", 1), ("tomato", 1), ("cucumber", 1)),
    "2": (("cheese", 2), ("bread", 2), ("beef", 1), ("tomato", 1), ("cucumber", 1)),
    "3": (("cheese", 2), ("bread", 2), ("bacon", 1), ("ham", 1), ("beef", 1)),
    "4": (("cheese", 2), ("bread", 2), ("bacon", 1), ("ham", 1), ("tomato", 1)),
    "5": (("cheese", 1), ("bread", 2), ("tomato", 2), ("cucumber", 1)),
    "6": (("cheese", 1), ("bread", 1), ("ham", 1), ("tomato", 1)),
}

DESCRIPTIONS = {
    "A": "Bread before cheese before veggie before meat",
    "B": "Bread before meat before veggie",
    "C": "Cheese before meat before bread and veggie",
    "D": "Veggie before meat",
    "E": "Prefer more than two ingredients in the workspace",
    "F": "Prefer at most two ingredients in the workspace",
}
# Every pairwise ordering each option's words imply (+1 = x before y); the rest are 0.
OPTION_SIGNS = {
    "A": {  # bread < cheese < veggie < meat
        "cheese_before_bread": -1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
        "bread_before_meat": 1,
        "bread_before_veggie": 1,
        "meat_before_veggie": -1,
    },
    "B": {"bread_before_meat": 1, "bread_before_veggie": 1, "meat_before_veggie": 1},
    "C": {  # cheese < meat < {bread, veggie}; bread vs veggie unordered
        "cheese_before_bread": 1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
        "bread_before_meat": -1,
        "meat_before_veggie": 1,
    },
    "D": {"meat_before_veggie": -1},
    # choice: "more than two" = sizes 3 and 4 alike; "at most two" implies "at most three"
    "E": {"workspace_size_le0": -1, "workspace_size_le1": -1, "workspace_size_le2": -1},
    "F": {"workspace_size_le2": 1, "workspace_size_le3": 1},
}

SPEC = RecipeSpec(
    name="sandwich",
    version="1",
    product="sandwich",
    catalogue=CATALOGUE,
    goal_class=GOAL_CLASS,
    class_type=CLASS_TYPE,
    order_pairs=ORDER_PAIRS,
    thresholds=(0, 1, 2, 3),
    human_put="PUT",
    human_returns=True,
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
        "bread_slice": ("bread slice", "bread slices"),
        "cheese": ("cheese slice", "cheese slices"),
        "bacon": ("bacon", "bacon"),
        "ham": ("ham", "ham"),
        "beef_patty": ("beef patty", "beef patties"),
        "tomato": ("tomato slice", "tomato slices"),
        "cucumber": ("cucumber slice", "cucumber slices"),
    }),
    places=MappingProxyType(recipe_places("sandwich", "sandwich")),
    product="sandwich",
    describe_order=("storage", "workspace", "sandwich", "robot_hand", "human_hand"),
    capacity=MappingProxyType({"workspace": 4}),
    counted=frozenset({"bread_slice", "cheese", "tomato", "cucumber"}),
)

# Random-utility preset written by `bench/calibrate.py` (refit 2026-12-21 on seeds 101-104 to the
# targets, held out on 7-9; docs/learning_sim.md "Presets"). Targets: inconsistency of the labels
# against the fixed rule, sec. 3 (0.27 ± 0.03 / 0.21 ± 0.02), the appendix's implicit-only
# discussion (0.04 ± 0.01 / 0.03 ± 0.01), robot rejection rate of the printed traces (0.30).
HUMANS = HumanPresets(
    random_utility=MappingProxyType({
        "beta": 2.127, "judge_noise": 0.288, "own_margin": 0.382, "perception_noise": 1.918,
        "button_margin": 0.087, "alt_margin": 0.04, "lapse": 0.003}),
    calibration_targets=MappingProxyType({
        "timestep_inconsistency": 0.27, "label_inconsistency": 0.21,
        "implicit_timestep_inconsistency": 0.04, "implicit_label_inconsistency": 0.03,
        "robot_rejection_rate": 0.30}),
    calibrated_on="7476bb2e285caa8a",  # recorded 2026-12-23 (fitted before fingerprints)
    # the step-level mixture judge (issue 25), fitted jointly with ρ's Beta on the same seeds
    # and targets (`bench/calibrate.py --human-model mixture`, 2026-12-23)
    mixture=MappingProxyType({
        "beta": 2.345, "judge_noise": 0.385, "own_margin": 0.625, "perception_noise": 2.067,
        "button_margin": 0.068, "alt_margin": 0.049, "lapse": 0.006, "rho_a": 1.0,
        "rho_b": 4.742}),
    mixture_calibrated_on="7476bb2e285caa8a",
    versions=MappingProxyType({"random_utility": "2026-12-21", "mixture": "2026-12-23"}),
)
