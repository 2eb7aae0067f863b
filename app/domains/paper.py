"""The paper's three domains as plugins, and the words their task panels and summaries say.

Registered like any lab's domain, through the ``implied_study.domains`` entry points in the
platform's pyproject.toml (``sandwich = "app.domains.paper:SANDWICH"``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from app.domains import (
    block_sorting,
    block_sorting_scene,
    paper_prompts,
    pizza,
    pizza_scene,
    sandwich,
    sandwich_scene,
)
from app.domains.names import DomainNames, count_text, item_name, listing
from app.domains.plugin import DomainPlugin, Words
from app.domains.recipe import RecipeDomain

__all__ = ["BLOCK_SORTING", "PAPER_DOMAINS", "PIZZA", "SANDWICH", "recipe_words",
           "sorting_words"]

PAPER_DOMAINS = ("sandwich", "block_sorting", "pizza")  # the ids the paper's tests and benches use


def recipe_rows(dom: RecipeDomain, names: DomainNames, state: Mapping[str, Any]
                ) -> list[dict[str, Any]]:
    """The target recipe per goal class: name with count, how many are on the product already."""
    on_product: dict[str, int] = {}
    for item in state.get(dom.spec.product, []):
        cls = dom.goal_class(item)
        on_product[cls] = on_product.get(cls, 0) + 1
    kinds = {c: k for k, c in reversed(dom.spec.goal_class.items())}  # bread -> bread_slice
    rows = []
    for cls, n in (state.get("recipe") or {}).items():
        done = min(on_product.get(cls, 0), n)
        rows.append({"text": count_text(dom.NAME, kinds.get(cls, cls), n), "need": n,
                     "done": done, "complete": done >= n})
    return rows


def recipe_words(dom: RecipeDomain, names: DomainNames) -> Words:
    """Panel words of a recipe domain: the target counts with done / still needed."""
    product = dom.spec.product
    place = names.places[product].name

    def goal(state: Mapping[str, Any], rule: str) -> dict[str, Any]:
        rows = recipe_rows(dom, names, state)
        return {"text": f"Make the {product} with exactly these ingredients:", "rows": rows,
                "done": sum(r["done"] for r in rows), "total": sum(r["need"] for r in rows),
                "progress": f"On {place}", "unit": "ingredients"}

    def summary(state: Mapping[str, Any]) -> str:
        made = ", ".join(item_name(dom.NAME, i) for i in state.get(product, [])) or "nothing"
        return f"The {product} has: {made}."

    def notes(text: str) -> list[str]:
        if "workspace" not in text:
            return []
        word = "workspace/on-pizza area" if "workspace/on-pizza area" in text else "workspace"
        shared, shelf = names.places["workspace"].name, names.places["storage"].name
        return [f"“The {word}” is {shared} between {shelf} and you: the robot puts "
                "ingredients there and you take them from there; it holds at most four."]

    return Words(names, goal, summary, preference_notes=notes)


def _sorting_notes(text: str) -> list[str]:
    """What "to red" / "to green" in the sorting options mean."""
    if not re.search(r"\bto (red|green)\b", text):
        return []
    return ["“To red” means into the red bin, “to green” into the green bin; the robot "
            "reaches only the red bin, you only the green one, the middle area is shared. "
            "“All other blocks either”: either bin is fine for the blocks not named."]


def sorting_words(names: DomainNames) -> Words:
    """Panel words of block sorting: the sorting rule and how many blocks are in a bin."""
    bins = block_sorting.BINS

    def goal(state: Mapping[str, Any], rule: str) -> dict[str, Any]:
        total = sum(len(v) for v in state.values() if isinstance(v, list))
        return {"text": f"Put all {total} blocks into the red bin or the green bin, following "
                        "your sorting rule (below).", "rows": [],
                "done": sum(len(state.get(b, [])) for b in bins), "total": total,
                "progress": "In a bin", "unit": "blocks"}

    def summary(state: Mapping[str, Any]) -> str:
        return " ".join(f"{names.places[b].heading}: "
                        f"{listing(block_sorting.DOMAIN.NAME, tuple(state.get(b, [])))}."
                        for b in bins)

    return Words(names, goal, summary, preference_heading="your sorting rule",
                 preference_notes=_sorting_notes)


SANDWICH = DomainPlugin(
    rules=sandwich.DOMAIN, words=recipe_words(sandwich.DOMAIN, sandwich.NAMES),
    scene=sandwich_scene, humans=sandwich.HUMANS, prompts=paper_prompts.SANDWICH)
PIZZA = DomainPlugin(
    rules=pizza.DOMAIN, words=recipe_words(pizza.DOMAIN, pizza.NAMES), scene=pizza_scene)
BLOCK_SORTING = DomainPlugin(
    rules=block_sorting.DOMAIN, words=sorting_words(block_sorting.NAMES),
    scene=block_sorting_scene, humans=block_sorting.HUMANS, prompts=paper_prompts.BLOCK_SORTING)
