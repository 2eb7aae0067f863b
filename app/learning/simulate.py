"""Simulated Study A cohorts: study pilots, load tests and the replay evaluation (sec. 3, 5.1).

The participant models are in `app.learning.humans` (the random-utility `SimulatedHuman`, the
default, the step-level mixture judge `MixtureHuman` and the former `BoltzmannHuman`). A cohort runs
as Study A did (`condition="mixed"`, the default): the first half of the participants teach a
robot that learns online under the Fixed-Rule condition, the rest under Human Implication;
"human" or "fixed" puts everyone in one.

Every random draw comes from an explicit generator: the human's own, and for the robot
`seed_rng(episode_seed, purpose, t)` (learning_contract.md), so a cohort replays from its seed,
participant by participant (each one is an independent unit a caller may run anywhere).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from app.domains import get_domain
from app.learning import metrics
from app.learning.evidence import Options, action_arrays, options_for, step_evidence
from app.learning.humans import (
    BoltzmannHuman,
    SimulatedHuman,
    default_judge,
    human_model,
    make_human,
)
from app.learning.implications import implication_names
from app.learning.learner import Belief, LearnerConfig, initial_belief, update
from app.learning.metrics import mean_se
from app.learning.policy import (
    PURPOSE_INITIAL_BELIEF,
    PURPOSE_ROBOT_ACTION,
    PURPOSE_SIMULATED_HUMAN,
    PURPOSE_UPDATE,
    robot_policy,
    sample_action,
    seed_rng,
)

__all__ = [
    "CONDITIONS",
    "BoltzmannHuman",
    "Cohort",
    "SimulatedHuman",
    "complete_human_model",
    "condition_of",
    "episode_history",
    "episode_seed",
    "human_stats",
    "participant_history",
    "participant_stats",
    "run_episode",
    "simulate_cohort",
    "simulate_participant",
]

CONDITIONS = ("mixed", "human", "fixed")
MAX_STEPS = 150  # an episode that has not completed by then is cut (recorded as not completed)


@dataclass(frozen=True)
class Step:
    """One recorded joint step: the state before it and everything the participant did."""

    t: int
    state: dict[str, Any]
    robot: str
    human: str
    feedback: bool | None
    robot_labels: dict[str, bool]
    human_labels: dict[str, bool]
    robot_blocked: bool = False
    estimate: tuple[float, ...] = ()  # ŵ after this step's update (what the server stores live)


@dataclass(frozen=True)
class Episode:
    """One task episode from an initial state."""

    initial_state: str
    seed: int
    steps: tuple[Step, ...]
    completed: bool
    estimate: tuple[float, ...] = ()  # ŵ the robot held at the episode's end (online learning)


@dataclass(frozen=True)
class Participant:
    """A simulated participant: true option and w, and the episodes they played."""

    participant: int
    option: str
    w_true: tuple[float, ...]
    episodes: tuple[Episode, ...]
    condition: str = "human"  # implication the robot learned with online (Study A condition)
    rho: float | None = None  # the mixture judge's own ρ, drawn from its Beta (issue 25)


@dataclass(frozen=True)
class Cohort:
    """A simulated Study A cohort of one domain, JSON-able with `to_dict`/`from_dict`."""

    domain: str
    domain_version: str
    seed: int
    config: dict[str, Any]
    human_model: dict[str, Any]
    participants: tuple[Participant, ...] = field(default=())
    condition: str = "human"  # "mixed" | "human" | "fixed" (per participant: `condition`)

    def conditions(self) -> dict[str, int]:
        """How many participants learned online under each condition."""
        names = dict.fromkeys(["fixed", "human", *(p.condition for p in self.participants)])
        return {c: sum(p.condition == c for p in self.participants) for c in names}

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and dicts only."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Cohort:
        """Inverse of `to_dict`."""
        people = tuple(
            Participant(
                int(p["participant"]), p["option"], tuple(p["w_true"]),
                tuple(
                    Episode(e["initial_state"], int(e["seed"]),
                            tuple(Step(**{**s, "estimate": tuple(s.get("estimate", ()))})
                                  for s in e["steps"]), bool(e["completed"]),
                            tuple(e.get("estimate", ())))
                    for e in p["episodes"]
                ),
                p.get("condition", data["config"].get("implication", "human")),
                p.get("rho"),
            )
            for p in data["participants"]
        )
        return cls(data["domain"], data["domain_version"], int(data["seed"]),
                   dict(data["config"]), dict(data["human_model"]), people,
                   data.get("condition", data["config"].get("implication", "human")))


def episode_seed(seed: int, participant: int, episode: int) -> int:
    """A 32-bit seed per (cohort seed, participant, episode) for `seed_rng`."""
    return int(np.random.SeedSequence([seed, participant, episode]).generate_state(1)[0])


def _step_options(domain: Any, state: Any, step: Step) -> list[Options]:
    """The robot (explicit) and human (implicit) feedback sets of one recorded step."""
    labels = {"robot": step.robot_labels, "human": step.human_labels}
    return [options_for(domain, state, agent, step.t, chosen, direct, labels[agent])
            for agent, chosen, direct in step_evidence(step.robot, step.feedback, step.human)]


def episode_history(domain: Any, episode: Episode) -> list[Options]:
    """The `Options` history of a recorded episode (states, actions, direct evidence, labels)."""
    out: list[Options] = []
    for step in episode.steps:
        out += _step_options(domain, domain.state_from_dict(step.state), step)
    return out


def participant_history(domain: Any, participant: Participant) -> list[Options]:
    """All episodes of a participant chained, in play order."""
    return [o for e in participant.episodes for o in episode_history(domain, e)]


def run_episode(
    domain: Any,
    initial_state: Any,
    human: SimulatedHuman | BoltzmannHuman,
    config: LearnerConfig,
    belief: Belief,
    seed: int,
    history: Sequence[Options] = (),
    max_steps: int = MAX_STEPS,
    llm: Any = None,
) -> tuple[Episode, Belief, list[Options]]:
    """Play one episode with the robot learning online after every step.

    The robot samples π_R on its current estimate (rng `seed_rng(seed, 1, t)`), the human acts and
    responds, then `update(config, history, belief, seed_rng(seed, 2, t))` refines the belief on
    the whole history (previous episodes included). Study A's Human-Implication condition is
    `config.implication == "human"` (the default of `simulate_cohort`).
    """
    which = str(initial_state)
    state = domain.initial_state(initial_state)
    hist = list(history)
    steps: list[Step] = []
    for t in range(max_steps):
        if domain.is_complete(state):
            break
        actions, r_goal, phi = action_arrays(domain, state, "robot")
        probs = robot_policy(config, r_goal, phi, belief.estimate)
        robot = actions[sample_action(probs, seed_rng(seed, PURPOSE_ROBOT_ACTION, t))].key
        human_key = human.choose(state)
        feedback, robot_labels, human_labels = human.respond(state, robot, human_key)
        after, blocked = domain.step_outcome(state, robot, human_key)
        step = Step(t, domain.state_to_dict(state), robot, human_key, feedback, robot_labels,
                    human_labels, bool(blocked))
        hist += _step_options(domain, state, step)
        belief = update(config, hist, belief, seed_rng(seed, PURPOSE_UPDATE, t), llm=llm).belief
        steps.append(replace(step, estimate=tuple(float(x) for x in belief.estimate)))
        state = after
    episode = Episode(which, seed, tuple(steps), bool(domain.is_complete(state)),
                      tuple(float(x) for x in belief.estimate))
    return episode, belief, hist


def condition_of(index: int, participants: int, condition: str) -> str:
    """Participant `index`'s online condition: "mixed" puts the first half under Fixed-Rule,
    an implication name (Study A's "human", "fixed", or e.g. "implied" for Study B) everyone."""
    if condition != "mixed":
        if condition not in implication_names():
            raise ValueError(f"unknown condition {condition!r}; valid: mixed or an implication "
                             f"({', '.join(implication_names())})")
        return condition
    return "fixed" if index < participants // 2 else "human"


def simulate_participant(
    domain_name: str, index: int, option: str, episodes: int, seed: int, config: LearnerConfig,
    model: Mapping[str, Any], max_steps: int = MAX_STEPS,
) -> Participant:
    """One participant: initial states drawn without replacement, belief kept across episodes.

    The robot learns online with `config` (its `implication` is the participant's condition).
    """
    domain = get_domain(domain_name)
    rng = np.random.default_rng([seed, index, PURPOSE_SIMULATED_HUMAN])
    ids = list(domain.initial_state_ids)
    if episodes > len(ids):
        raise ValueError(f"{episodes} episodes but only {len(ids)} initial states")
    order = [ids[i] for i in rng.permutation(len(ids))[:episodes]]
    human = make_human(domain, option, rng, dict(model), config.gamma)
    dim = len(domain.feature_names)
    belief = initial_belief(dim, seed_rng(episode_seed(seed, index, 0), PURPOSE_INITIAL_BELIEF),
                            config.weight_samples)
    hist: list[Options] = []
    played = []
    for e, which in enumerate(order):
        ep, belief, hist = run_episode(domain, which, human, config, belief,
                                       episode_seed(seed, index, e), hist, max_steps)
        played.append(ep)
    return Participant(index, option, tuple(float(x) for x in human.w), tuple(played),
                       config.implication, getattr(human, "rho", None))


def simulate_cohort(
    domain: Any,
    participants: int,
    episodes: int = 3,
    seed: int = 0,
    config: LearnerConfig | None = None,
    human_model: Mapping[str, Any] | None = None,
    options: Sequence[str] | None = None,
    max_steps: int = MAX_STEPS,
    condition: str = "mixed",
    runner: Callable[[list[Callable[[], Participant]]], list[Participant]] | None = None,
) -> Cohort:
    """A Study A cohort: participant i holds option `options[i % len]` (A–F cycled by default).

    `condition` "mixed" (Study A: half Fixed-Rule, half Human, `condition_of`), "human" or
    "fixed" sets the implication each participant's robot learns with online; `config` gives
    every other learner setting. `human_model` is the participant model (`humans.human_model`;
    default: the domain's preset of `humans.default_judge`). `runner` runs the independent
    per-participant jobs (zero-argument callables) and returns their results in order (default:
    one by one).
    """
    if participants < 1 or episodes < 1:
        raise ValueError("participants and episodes must be >= 1")
    config = config or LearnerConfig()
    model = complete_human_model(domain.NAME, human_model)
    condition_of(0, participants, condition)  # validates the name
    names = list(options or domain.preference_options)
    jobs = [
        partial(simulate_participant, domain.NAME, i, names[i % len(names)], episodes, seed,
                replace(config, implication=condition_of(i, participants, condition)), model,
                max_steps)
        for i in range(participants)
    ]
    people = tuple(runner(jobs) if runner is not None else [job() for job in jobs])
    return Cohort(domain.NAME, domain.VERSION, seed, config.to_dict(), model, people, condition)


def complete_human_model(domain_name: str, given: Mapping[str, Any] | None) -> dict[str, Any]:
    """The complete human model: its kind's ("model", default `humans.default_judge`) preset +
    `given`."""
    given = dict(given or {})
    return human_model(given.pop("model", None) or default_judge(domain_name), domain_name,
                       given)


def _modality(history: Sequence[Options], collaborator: str | None) -> list[Options]:
    """The feedback sets of one collaborator (all for None); steps keep their `t`."""
    return [o for o in history if collaborator is None or o.collaborator == collaborator]


def _stat(values: Sequence[float]) -> dict[str, float | None]:
    """{"mean", "se"} over participants (nan -> None, so the JSON stays strict)."""
    mean, se = mean_se(values)
    return {"mean": None if math.isnan(mean) else mean, "se": None if math.isnan(se) else se}


def participant_stats(domain: Any, participant: Participant) -> dict[str, float]:
    """One participant's behaviour statistics: sec. 3 inconsistencies per modality, rejections."""
    hist = participant_history(domain, participant)
    out: dict[str, float] = {}
    for name, who in (("", None), ("implicit_", "human"), ("explicit_", "robot")):
        part = _modality(hist, who)
        out[f"{name}timestep_inconsistency"] = metrics.timestep_inconsistency(part)
        out[f"{name}label_inconsistency"] = metrics.label_inconsistency(part)
    presses = [s.feedback for e in participant.episodes for s in e.steps
               if s.feedback is not None]
    out["robot_rejection_rate"] = (float(np.mean([not f for f in presses])) if presses
                                   else math.nan)
    return out


def human_stats(domain: Any, cohort: Cohort) -> dict[str, Any]:
    """The cohort's behaviour statistics, mean ± SE over participants (issue 14's schema)."""
    rows = [participant_stats(domain, p) for p in cohort.participants]

    def stat(key: str) -> dict[str, float | None]:
        return _stat([r[key] for r in rows])

    def pair(prefix: str) -> dict[str, Any]:
        return {k: stat(f"{prefix}{k}") for k in ("timestep_inconsistency",
                                                  "label_inconsistency")}

    return {**pair(""), "implicit": pair("implicit_"), "explicit": pair("explicit_"),
            "robot_rejection_rate": stat("robot_rejection_rate")}
