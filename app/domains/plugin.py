"""A domain plugin: one object per collaboration domain, in layers (docs/adding-a-domain.md).

Only ``rules`` is required (simulation, replay, evaluate, power); ``words`` and ``scene`` are what
serving participants needs; ``humans`` (simulated-participant presets) and ``prompts`` (LLM
baselines) are optional. A study is refused at load, with one message naming the layer, when it
needs one its domain lacks (`require`). Nothing here imports MuJoCo.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from app.domains.base import Domain, State
from app.domains.common_scene import Look, Position
from app.domains.names import DomainNames

__all__ = ["LAYERS", "DomainError", "DomainPlugin", "HumanPresets", "MissingLayer",
           "PromptPieces", "Scene", "Words"]

LAYERS = ("rules", "words", "scene", "humans", "prompts")

# goal(state dict, rule text) -> the task panel's goal (keys: text, rows, done, total, progress)
GoalWords = Callable[[Mapping[str, Any], str], dict[str, Any]]


@dataclass(frozen=True)
class Words:
    """What a participant reads of a domain: the names table, the panel's goal, round summaries.

    ``goal(state, rule)`` returns ``{"text", "rows", "done", "total", "progress"}``: one goal
    sentence, an optional checklist (``{"text", "need", "done", "complete"}`` rows), the count
    done of total and the words before it ("In a bin"); ``summary(state)`` says what a finished
    round made. ``preference_heading`` is added to the panel's "Your preference" heading.
    """

    names: DomainNames
    goal: GoalWords
    summary: Callable[[Mapping[str, Any]], str]
    preference_heading: str = ""
    # the options' words joined -> one-sentence definitions of the places they name (the
    # preference page's glossary, app.study.glossary); None: only the generic ones
    preference_notes: Callable[[str], list[str]] | None = None


class Scene(Protocol):
    """A MuJoCo view of the domain's states (a module works): the places, looks and a layout.

    ``XML`` holds the static places (no arm rig: the platform inserts the standard one);
    ``layout(state)`` maps every item to a position; labels read ``PLACE_LABELS`` (label site
    suffix -> text) and ``STACKS`` (locations labelled as one pile); ``TABLE_ROWS`` is the part of
    the frame the "table" view keeps; ``VERSION`` is part of every frame and clip cache key.
    """

    XML: Path
    VERSION: str
    TABLE_ROWS: tuple[float, float]
    STACKS: tuple[str, ...]
    PLACE_LABELS: Mapping[str, str]

    def look(self, item: str) -> Look: ...
    def layout(self, state: State) -> dict[str, Position]: ...


@dataclass(frozen=True)
class HumanPresets:
    """Simulated-participant parameters (``random_utility`` and ``mixture`` judges, issue 25) and
    what they were fitted to."""

    random_utility: Mapping[str, float]
    calibration_targets: Mapping[str, float] = field(default_factory=dict)  # may be empty
    # the behaviour fingerprint (app.domains.fingerprint) of the domain the preset was calibrated
    # on; `implied simulate` / `power` warn when the installed domain's differs ("": not recorded)
    calibrated_on: str = ""
    mixture: Mapping[str, float] = field(default_factory=dict)  # {} : no mixture preset
    mixture_calibrated_on: str = ""
    versions: Mapping[str, str] = field(default_factory=dict)  # judge -> preset version (fit date)

    def preset(self, kind: str) -> Mapping[str, float]:
        """The parameters of judge `kind` (empty when this domain has none)."""
        return {"random_utility": self.random_utility, "mixture": self.mixture}.get(kind, {})

    def fingerprint(self, kind: str) -> str:
        """The behaviour fingerprint judge `kind`'s preset was calibrated on ("": unknown)."""
        return {"random_utility": self.calibrated_on,
                "mixture": self.mixture_calibrated_on}.get(kind, "")


@dataclass(frozen=True)
class PromptPieces:
    """The domain's parts of the LLM baselines' prompt (appendix "Prompts for LLM Baselines").

    ``intro`` may contain ``{collaboration}``, replaced by the text every domain's prompt shares.
    """

    intro: str
    goal_label: str  # "Sandwich recipe goal"
    goal_text: Callable[[State], str]  # the goal line of an episode starting in a state
    action_note: Callable[[str], str] = lambda key: ""  # "meat" -> "PICK ham storage (meat)"
    dimension_text: Callable[[str], str] = lambda feature: feature.replace("_", " ")


class DomainError(ValueError):
    """A domain id that is unknown, claimed twice, failed to load or lacks a needed layer."""


class MissingLayer(DomainError):
    """A study or command needs a layer the domain plugin does not provide."""


@dataclass(frozen=True, eq=False)  # compared and hashed by identity
class DomainPlugin:
    """One domain: its rules (required) and optional layers; `id` is the rules' NAME.

    `distribution` and `distribution_version` are filled in by the registry from the installed
    package that declared the entry point (``""`` for a ``module:attr`` pilot, "unpackaged").
    """

    rules: Domain
    words: Words | None = None
    scene: Scene | None = None
    humans: HumanPresets | None = None
    prompts: PromptPieces | None = None
    distribution: str = ""
    distribution_version: str = ""
    source: str = ""  # the entry point value or "module:attr" it was loaded from

    @property
    def id(self) -> str:
        """The domain id studies and data name it by (the rules' NAME)."""
        return self.rules.NAME

    @property
    def version(self) -> str:
        """The rules' VERSION, stored with every episode."""
        return str(self.rules.VERSION)

    @property
    def layers(self) -> tuple[str, ...]:
        """The layers this plugin provides, in LAYERS order."""
        return tuple(name for name in LAYERS if getattr(self, name) is not None)

    def require(self, *layers: str, why: str = "") -> DomainPlugin:
        """This plugin, or MissingLayer naming the first of `layers` it lacks."""
        for name in layers:
            if name not in LAYERS:
                raise ValueError(f"unknown layer {name!r}; valid: {', '.join(LAYERS)}")
            if getattr(self, name) is None:
                reason = f" ({why})" if why else ""
                raise MissingLayer(
                    f"domain {self.id!r} has no {name!r} layer{reason}; it provides: "
                    f"{', '.join(self.layers)} (docs/adding-a-domain.md)")
        return self


def check_plugin(plugin: Any, source: str) -> DomainPlugin:
    """`plugin` if it is a DomainPlugin whose rules name an id, else a TypeError naming `source`."""
    if not isinstance(plugin, DomainPlugin):
        raise TypeError(f"{source} is a {type(plugin).__name__}, not an "
                        "app.domains.plugin.DomainPlugin")
    name = getattr(plugin.rules, "NAME", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"{source}: rules.NAME must be a non-empty string")
    return plugin
