"""The registry of implication models by name: `get_implication(name)`, `register(name, fn)`.

The built-in models live in app.learning.implication and the LLM baselines in app.learning.llm;
each registers its models when imported, and the registry imports a model's module the first time
its name is asked for (by name, Gymnasium's entry-point way), so neither module is imported here
and the LLM client only loads when an LLM model is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

ImplicationModel = Callable[..., tuple[list[dict[str, bool]], dict[str, Any]]]
LLM_NAMES = ("llm", "llm_h", "llm_b", "llm_hb")  # the offline baselines of sec. 5.1
_MODULES = {
    **dict.fromkeys(("fixed", "human", "implied", "no_prior", "implied_knn"),
                    "app.learning.implication"),
    **dict.fromkeys(LLM_NAMES, "app.learning.llm"),
}
_REGISTRY: dict[str, ImplicationModel] = {}


def register(name: str, fn: ImplicationModel) -> ImplicationModel:
    """Make `fn` selectable as `name` (re-registering a name replaces it)."""
    _REGISTRY[name] = fn
    return fn


def implication_names() -> tuple[str, ...]:
    """Every selectable name, those of modules not imported yet included."""
    return tuple(dict.fromkeys([*_MODULES, *_REGISTRY]))


def get_implication(name: str) -> ImplicationModel:
    """The model registered as `name`, importing the module that defines it on first use."""
    if name not in _REGISTRY and name in _MODULES:
        try:
            importlib.import_module(_MODULES[name])
        except ImportError as exc:
            raise ValueError(f"implication {name!r} needs {_MODULES[name]}: {exc}") from exc
    if name not in _REGISTRY:
        raise ValueError(f"unknown implication {name!r}; valid: {', '.join(implication_names())}")
    return _REGISTRY[name]
