"""Simulated participants for piloting a study, load tests and the replay evaluation (sec. 3, 5.1).

The human model. A participant holds a true preference option (unit w of the domain) and the
combined reward of sec. 2, R_c(s, a) = R_goal_c(s, a) + γ w·φ_c(s, a), for either collaborator c.

* Acting (implicit feedback): Boltzmann-rational on R_H, P(a) ∝ exp(β R_H(s, a)), by default
  with β = 0.5, half the rationality PIE's β_imp = 1 assumes (a modelling assumption, see
  `HUMAN_DEFAULTS`).
* Judging (explicit feedback and every label): an action of c is *accepted* iff its noisy reward
  comes within `tolerance` of the best action c had, R_c(s, a) + ε_a ≥ max_a' R_c(s, a') −
  tolerance, ε_a ~ N(0, noise²) drawn once per judgement. With `threshold` set, an action that
  clears that absolute bar passes too (bar = min(threshold, max R_c − tolerance)). The robot's
  executed action gets its button press from this rule; every unchosen robot action and every
  unchosen own action is labelled by it as well.

The fixed rule (sec. 2) instead labels every alternative with the opposite of the chosen action's
label, so it disagrees with this human whenever several actions are (nearly) equally good or
equally bad, which is how the paper's participants disagreed with it (sec. 3). `docs/
learning_sim.md` reports the timestep / label inconsistency the defaults give next to the paper's.

Every random draw comes from an explicit generator: the human's own, and for the robot
`seed_rng(episode_seed, purpose, t)` (learning_contract.md), so a cohort replays from its seed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from app.learning.evidence import Options, action_arrays, match_key, options_for, step_evidence
from app.learning.learner import Belief, LearnerConfig, initial_belief, update
from app.learning.policy import (
    PURPOSE_INITIAL_BELIEF,
    PURPOSE_ROBOT_ACTION,
    PURPOSE_SIMULATED_HUMAN,
    PURPOSE_UPDATE,
    combined_reward,
    robot_policy,
    sample_action,
    seed_rng,
)

__all__ = [
    "HUMAN_DEFAULTS",
    "Cohort",
    "SimulatedHuman",
    "episode_history",
    "episode_seed",
    "participant_history",
    "run_episode",
    "simulate_cohort",
]

# Defaults of the human model (docs/learning_sim.md, "Calibration of β"). Acting at half the
# rationality PIE assumes (β_imp = 1) is a modelling assumption: with it the participant's own
# labels beat the fixed rule on L2 by about the paper's margin (block sorting Human vs Fixed-Rule
# 0.40 vs 0.60, paper 0.39 vs 0.60); at β ≥ β_imp the fixed rule's implicit sets are close to the
# human's own choice model and the gap vanishes. The price: in sandwich the human then disagrees
# with the fixed rule on its own actions far more than the paper's participants did.
# threshold None = off: the judge is purely relative ("within `tolerance` of the best").
BETA, NOISE, TOLERANCE = 0.5, 0.25, 0.5
HUMAN_DEFAULTS: dict[str, float | None] = {
    "beta": BETA, "noise": NOISE, "tolerance": TOLERANCE, "threshold": None,
}
MAX_STEPS = 150  # an episode that has not completed by then is cut (recorded as not completed)


class SimulatedHuman:
    """A participant with true preference `option`: acts on R_H, judges actions of both agents.

    beta: rationality of its own action choice; noise: SD of the reward noise of each judgement;
    threshold: the combined reward an action must reach to be accepted on its own merit
    (None: no such bar, only nearness to the best counts);
    tolerance: how far below the best available reward an action may fall and still be accepted.
    """

    def __init__(
        self,
        domain: Any,
        option: str,
        rng: np.random.Generator,
        beta: float = BETA,
        noise: float = NOISE,
        tolerance: float = TOLERANCE,
        threshold: float | None = None,
        gamma: float = 5.0,
    ) -> None:
        if option not in domain.preference_options:
            valid = ", ".join(domain.preference_options)
            raise ValueError(f"unknown preference option {option!r}; valid: {valid}")
        if beta < 0 or noise < 0 or tolerance < 0:
            raise ValueError("beta, noise and tolerance must be >= 0")
        self.domain = domain
        self.option = option
        self.rng = rng
        self.beta = beta
        self.noise = noise
        self.tolerance = tolerance
        self.threshold = threshold
        self.gamma = gamma
        self.w = np.asarray(domain.preference_options[option], dtype=float)

    def params(self) -> dict[str, float | None]:
        """The model's parameters, for the record."""
        return {"beta": self.beta, "noise": self.noise, "tolerance": self.tolerance,
                "threshold": self.threshold, "gamma": self.gamma}

    def rewards(self, state: Any, agent: str) -> tuple[list[str], np.ndarray]:
        """Feasible keys of `agent` and their combined reward under the true w."""
        actions, r_goal, phi = action_arrays(self.domain, state, agent)
        return [a.key for a in actions], combined_reward(r_goal, phi, self.w, self.gamma)

    def choose(self, state: Any) -> str:
        """The human's own action: a Boltzmann draw on R_H (implicit feedback)."""
        keys, reward = self.rewards(state, "human")
        logits = self.beta * (reward - reward.max())
        probs = np.exp(logits) / np.exp(logits).sum()
        return keys[sample_action(probs, self.rng)]

    def judge(self, state: Any, agent: str) -> dict[str, bool]:
        """Accepted? per feasible action of `agent`: good enough or near the best, noisily."""
        keys, reward = self.rewards(state, agent)
        noisy = reward + self.noise * self.rng.standard_normal(len(keys))
        bar = reward.max() - self.tolerance
        if self.threshold is not None:
            bar = min(self.threshold, bar)
        return {k: bool(v >= bar) for k, v in zip(keys, noisy, strict=True)}

    def respond(self, state: Any, robot_key: str, human_key: str) -> tuple[bool, dict, dict]:
        """Button press on the robot's action and labels of both agents' unchosen actions.

        Keys may name an instance of a collapsed action (``PICK cucumber2 storage``).
        """
        robot = self.judge(state, "robot")
        human = self.judge(state, "human")
        feedback = robot.pop(tuple(robot)[match_key(tuple(robot), robot_key)])
        human.pop(tuple(human)[match_key(tuple(human), human_key)])
        return feedback, robot, human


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


@dataclass(frozen=True)
class Episode:
    """One task episode from an initial state."""

    initial_state: str
    seed: int
    steps: tuple[Step, ...]
    completed: bool


@dataclass(frozen=True)
class Participant:
    """A simulated participant: true option and w, and the episodes they played."""

    participant: int
    option: str
    w_true: tuple[float, ...]
    episodes: tuple[Episode, ...]


@dataclass(frozen=True)
class Cohort:
    """A simulated Study A cohort of one domain, JSON-able with `to_dict`/`from_dict`."""

    domain: str
    domain_version: str
    seed: int
    config: dict[str, Any]
    human_model: dict[str, float | None]
    participants: tuple[Participant, ...] = field(default=())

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
                            tuple(Step(**s) for s in e["steps"]), bool(e["completed"]))
                    for e in p["episodes"]
                ),
            )
            for p in data["participants"]
        )
        return cls(data["domain"], data["domain_version"], int(data["seed"]),
                   dict(data["config"]), dict(data["human_model"]), people)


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
    human: SimulatedHuman,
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
        steps.append(step)
        state = after
    episode = Episode(which, seed, tuple(steps), bool(domain.is_complete(state)))
    return episode, belief, hist


def _participant(
    domain: Any, index: int, option: str, episodes: int, seed: int, config: LearnerConfig,
    human_model: Mapping[str, float | None], max_steps: int,
) -> Participant:
    """One participant: initial states drawn without replacement, belief kept across episodes."""
    rng = np.random.default_rng([seed, index, PURPOSE_SIMULATED_HUMAN])
    ids = list(domain.initial_state_ids)
    if episodes > len(ids):
        raise ValueError(f"{episodes} episodes but only {len(ids)} initial states")
    order = [ids[i] for i in rng.permutation(len(ids))[:episodes]]
    human = SimulatedHuman(domain, option, rng, gamma=config.gamma, **human_model)
    dim = len(domain.feature_names)
    belief = initial_belief(dim, seed_rng(episode_seed(seed, index, 0), PURPOSE_INITIAL_BELIEF),
                            config.weight_samples)
    hist: list[Options] = []
    played = []
    for e, which in enumerate(order):
        ep, belief, hist = run_episode(domain, which, human, config, belief,
                                       episode_seed(seed, index, e), hist, max_steps)
        played.append(ep)
    return Participant(index, option, tuple(float(x) for x in human.w), tuple(played))


def simulate_cohort(
    domain: Any,
    participants: int,
    episodes: int = 3,
    seed: int = 0,
    config: LearnerConfig | None = None,
    human_model: Mapping[str, float | None] | None = None,
    options: Sequence[str] | None = None,
    max_steps: int = MAX_STEPS,
) -> Cohort:
    """A Study A cohort: participant i holds option `options[i % len]` (A–F cycled by default).

    The robot learns online with `config` (implication "human" unless the config says otherwise
    explicitly: pass `LearnerConfig(implication="fixed")` for the Fixed-Rule condition).
    """
    if participants < 1 or episodes < 1:
        raise ValueError("participants and episodes must be >= 1")
    config = config or replace(LearnerConfig(), implication="human")
    model = {**HUMAN_DEFAULTS, **(human_model or {})}
    unknown = set(model) - set(HUMAN_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown human-model parameter(s) {sorted(unknown)}; "
                         f"valid: {', '.join(HUMAN_DEFAULTS)}")
    names = list(options or domain.preference_options)
    people = tuple(
        _participant(domain, i, names[i % len(names)], episodes, seed, config, model, max_steps)
        for i in range(participants)
    )
    return Cohort(domain.NAME, domain.VERSION, seed, config.to_dict(), model, people)
