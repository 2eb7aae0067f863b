"""How long a session of a study file takes (issue 23): an estimate from simulated rollouts.

A session's length is counted, not guessed: the pages the study file makes (consent, surveys,
quiz items, one preference page a task, and per step an action page and a feedback page), and per
step how many actions are listed and how many judgments the feedback page asks for, taken from
simulated participants playing the study's own tasks (`app.learning.simulate.run_episode`, the
study's learner and step cap). The counts are then priced at a documented human rate (`Rates`,
docs/participant_flow.md "Session length"), with a low and a high judgment rate for a range.
The consent text's stated minutes are compared with the estimate (`consent_minutes`, `check`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.domains import get_domain
from app.domains.feasible import feasible
from app.learning.learner import LearnerConfig, initial_belief
from app.learning.policy import PURPOSE_INITIAL_BELIEF, PURPOSE_SIMULATED_HUMAN, seed_rng
from app.learning.simulate import complete_human_model, episode_seed, make_human, run_episode
from app.study.config import StudyConfig, TaskSpec

__all__ = ["Estimate", "Rates", "check", "consent_minutes", "estimate", "simulate_counts"]

TOLERANCE = 0.25  # the consent's stated minutes may differ from the estimate by this share
_WORDS_A_SECOND = 200 / 60  # reading rate, 200 words a minute


@dataclass(frozen=True)
class Rates:
    """Seconds a participant spends per unit of work (docs/participant_flow.md "Session length").

    `judgment`: one acceptable / not-acceptable answer (the robot's action or one label): the
    issue 23 walk-through watched 2.5–4.5 s, so 3.5 s, with `judgment_low`/`_high` for the range.
    `page`: the server's answer and the pictures arriving, plus finding the button, per page.
    """

    judgment: float = 3.5
    judgment_low: float = 2.5
    judgment_high: float = 4.5
    optional_feedback: float = 1.5  # Study B's Good / Bad / No feedback (deciding whether to)
    page: float = 1.0
    action_base: float = 3.0  # looking at the picture and deciding, plus per listed action:
    action_per_choice: float = 0.5
    feedback_read: float = 2.0  # "What happened": the two moves, besides watching the clip
    clip: float = 2.6  # the step's motion clip plays once (docs/rendering.md)
    choice_question: float = 6.0  # a select / number survey question
    text_question: float = 20.0  # a required free-text question (optional ones: 5 s)
    decide_preference: float = 15.0  # choosing among the options, after reading them
    summary: float = 6.0  # "Round done" / "Task done"

    def reading(self, text: str) -> float:
        """Seconds to read `text` at 200 words a minute."""
        return len(text.split()) / _WORDS_A_SECOND


@dataclass(frozen=True)
class StepCount:
    """What one simulated step puts on the action and the feedback page."""

    listed: int  # own actions listed on the action page
    robot_unchosen: int
    human_unchosen: int


@dataclass(frozen=True)
class Estimate:
    """A session's estimated minutes (mid, low, high) and what they are made of."""

    minutes: float
    low: float
    high: float
    steps: float  # mean steps a session
    judgments: float  # mean acceptable / not-acceptable answers a session
    parts: dict[str, float]  # minutes per page kind (at the mid rate)
    labels_per_step: dict[str, float]  # per task domain: mean unchosen labels a step
    rollouts: int  # simulated participants per task

    def to_dict(self) -> dict[str, Any]:
        return {"minutes": self.minutes, "low": self.low, "high": self.high,
                "steps": self.steps, "judgments": self.judgments, "parts": dict(self.parts),
                "labels_per_step": dict(self.labels_per_step), "rollouts": self.rollouts}


def simulate_counts(cfg: StudyConfig, task: TaskSpec, implication: str, seed: int,
                    option: str | None = None, initial_states: list[str] | None = None,
                    episodes: int | None = None) -> list[StepCount]:
    """The steps one simulated participant plays in `task` (its episodes, the study's learner,
    step cap and `implication`), as counts of what each step's pages list."""
    dom = get_domain(task.domain)
    rng = np.random.default_rng([seed, PURPOSE_SIMULATED_HUMAN])
    pool = list(initial_states or task.initial_states)
    order = [pool[i] for i in rng.permutation(len(pool))[:episodes or task.episodes]]
    names = list(dom.preference_options)
    option = option or names[int(rng.integers(len(names)))]
    config = LearnerConfig.from_dict({**cfg.learning.model_dump(), "implication": implication})
    # the calibrated random-utility participant where the domain has a preset, else Boltzmann
    try:
        model = complete_human_model(dom.NAME, None)
    except ValueError:  # no preset (no 'humans' layer on the domain's plugin)
        model = complete_human_model(dom.NAME, {"model": "boltzmann"})
    human = make_human(dom, option, rng, model, config.gamma)
    belief = initial_belief(len(dom.feature_names),
                            seed_rng(episode_seed(seed, 0, 0), PURPOSE_INITIAL_BELIEF),
                            config.weight_samples)
    history: list = []
    counts: list[StepCount] = []
    for e, which in enumerate(order):
        played, belief, history = run_episode(dom, which, human, config, belief,
                                              episode_seed(seed, 0, e), history, cfg.max_steps)
        for step in played.steps:
            state = dom.state_from_dict(step.state)
            listed = len(feasible(dom, state, "human"))
            robot = len(feasible(dom, state, "robot"))
            counts.append(StepCount(listed, robot - 1, listed - 1))
    return counts


def _blocks(cfg: StudyConfig) -> list[tuple[TaskSpec, str]]:
    """(task, implication) of every block one participant plays (the practice excluded).

    Between subjects a participant has one condition; each is simulated in turn (`rollouts`
    participants cycle through them). Within subjects every condition plays every task.
    """
    if cfg.design == "within":
        return [(t, c.implication) for c in cfg.conditions for t in cfg.tasks]
    return [(t, "") for t in cfg.tasks]


def _survey_seconds(fields: list[Any], rates: Rates) -> float:
    """Seconds to read and answer survey `fields` (one page)."""
    return sum(rates.reading(f.label) + (rates.choice_question if f.type != "text" else
                                         rates.text_question if f.required else 5.0)
               for f in fields)


def _fixed_seconds(cfg: StudyConfig, rates: Rates) -> dict[str, float]:
    """Seconds of the pages whose length does not depend on the rollouts."""
    parts = {
        "consent": rates.page + rates.reading(cfg.consent_text) + 3.0,
        "demographics": rates.page + _survey_seconds(cfg.demographics, rates),
        "instructions": rates.page + rates.reading(cfg.instructions_text) + 5.0,
        "quiz": sum(rates.page + rates.reading(q.question + " " + " ".join(q.choices)) + 5.0
                    for q in cfg.quiz),
        "post_study": rates.page + _survey_seconds(cfg.post_study, rates) if cfg.post_study
        else 0.0,
        "comparison": rates.page + _survey_seconds(cfg.comparison, rates) if cfg.comparison
        else 0.0,
    }
    if cfg.practice is not None:
        parts["practice_intro"] = rates.page + rates.reading(cfg.practice.text) + 5.0
    if cfg.design == "within":
        parts["condition_intro"] = len(cfg.conditions) * (rates.page + 10.0)
    return parts


def _preference_seconds(cfg: StudyConfig, rates: Rates) -> float:
    """One preference page per task block (Study B reuses the first choice: one page)."""
    seconds = 0.0
    tasks = cfg.tasks if cfg.design == "between" else cfg.tasks[:1]
    for task in tasks:
        words = " ".join(get_domain(task.domain).preference_descriptions.values())
        seconds += rates.page + rates.reading(words) + rates.decide_preference
    return seconds


def _step_seconds(step: StepCount, cfg: StudyConfig, rates: Rates, judgment: float) -> tuple[
        float, float, int]:
    """(action page, feedback page) seconds of one step and its number of judgments."""
    action = rates.page + rates.action_base + rates.action_per_choice * step.listed
    labels = step.robot_unchosen + step.human_unchosen if cfg.label_unchosen else 0
    explicit = rates.optional_feedback if cfg.feedback_optional else judgment
    feedback = (rates.page + rates.feedback_read + (rates.clip if cfg.motion else 0.0)
                + explicit + judgment * labels)
    return action, feedback, labels + (0 if cfg.feedback_optional else 1)


def estimate(cfg: StudyConfig, rates: Rates | None = None, rollouts: int = 6,
             seed: int = 0) -> Estimate:
    """The estimated session length of `cfg`: `rollouts` simulated participants per block."""
    rates = rates or Rates()
    blocks = _blocks(cfg)
    conditions = [c.implication for c in cfg.conditions]
    runs: list[list[list[StepCount]]] = []  # per rollout: per block the steps
    for r in range(rollouts):
        plan = [(t, imp or conditions[r % len(conditions)]) for t, imp in blocks]
        runs.append([simulate_counts(cfg, t, imp, seed=seed * 1000 + r * 31 + i)
                     for i, (t, imp) in enumerate(plan)])
        if cfg.practice is not None:
            practice = TaskSpec(domain=cfg.practice.domain, title=cfg.practice.title, episodes=1,
                                initial_states=[cfg.practice.initial_state])
            runs[-1].append(simulate_counts(cfg, practice, conditions[0], seed=seed + r + 7))
    fixed = _fixed_seconds(cfg, rates)
    fixed["preference"] = _preference_seconds(cfg, rates)
    # a "Task done" page ends every block (the practice included), "Round done" the other rounds
    ends = len(blocks) + (1 if cfg.practice is not None else 0)
    fixed["task_done"] = ends * (rates.page + rates.summary)
    fixed["round_done"] = sum(t.episodes - 1 for t, _ in blocks) * (rates.page + rates.summary)

    def session_seconds(judgment: float) -> tuple[float, float, float, float, float]:
        action = feedback = judged = steps = 0.0
        for run in runs:
            for block in run:
                for step in block:
                    a, f, j = _step_seconds(step, cfg, rates, judgment)
                    action, feedback, judged, steps = action + a, feedback + f, judged + j, \
                        steps + 1
        n = len(runs)
        return action / n, feedback / n, judged / n, steps / n, sum(fixed.values())

    action, feedback, judged, steps, rest = session_seconds(rates.judgment)
    parts = {k: v / 60 for k, v in fixed.items() if v}
    parts["action"], parts["feedback"] = action / 60, feedback / 60
    low = sum(session_seconds(rates.judgment_low)[:2]) + rest
    high = sum(session_seconds(rates.judgment_high)[:2]) + rest
    per_domain: dict[str, list[int]] = {}
    for run in runs:
        for (task, _), block in zip(blocks, run, strict=False):
            per_domain.setdefault(task.domain, []).extend(
                s.robot_unchosen + s.human_unchosen for s in block)
    labels = {d: float(np.mean(v)) if v and cfg.label_unchosen else 0.0
              for d, v in per_domain.items()}
    return Estimate(minutes=(action + feedback + rest) / 60, low=low / 60, high=high / 60,
                    steps=steps, judgments=judged, parts=parts, labels_per_step=labels,
                    rollouts=rollouts)


_MINUTES = re.compile(r"(\d+)(?:\s*(?:-|–|to)\s*(\d+))?\s*(?:minutes|min\b)", re.IGNORECASE)


def consent_minutes(text: str) -> float | None:
    """The minutes the consent text states ("about 40 minutes"; a range's midpoint), or None."""
    found = _MINUTES.search(text)
    if found is None:
        return None
    low = float(found.group(1))
    high = float(found.group(2)) if found.group(2) else low
    return (low + high) / 2


def check(cfg: StudyConfig, est: Estimate) -> list[str]:
    """Warnings about the stated length: the consent's minutes against the estimate."""
    stated = consent_minutes(cfg.consent_text)
    if stated is None:
        return ["the consent text states no duration (e.g. \"about 60 minutes\"); participants "
                f"should know: the estimate is {math.ceil(est.minutes)} minutes"]
    off = (stated - est.minutes) / est.minutes
    if abs(off) > TOLERANCE:
        return [f"the consent text says {stated:g} minutes but the estimate is "
                f"{est.minutes:.0f} minutes ({est.low:.0f}–{est.high:.0f}); it differs by "
                f"{abs(off):.0%} (more than {TOLERANCE:.0%}): state what the session takes"]
    return []


def with_options(cfg: StudyConfig, episodes: int | None = None,
                 max_steps: int | None = None) -> StudyConfig:
    """`cfg` shortened as a lab may (every task's episodes, the step cap): a what-if."""
    changes: dict[str, Any] = {}
    if episodes is not None:
        changes["tasks"] = [replace_task(t, episodes) for t in cfg.tasks]
    if max_steps is not None:
        changes["max_steps"] = max_steps
    return cfg.model_copy(update=changes)


def replace_task(task: TaskSpec, episodes: int) -> TaskSpec:
    """`task` with `episodes` episodes (at most its pool of initial states)."""
    return task.model_copy(update={"episodes": min(episodes, len(task.initial_states))})



_DASHBOARD: dict[str, tuple[Estimate, list[str]]] = {}  # by the version's content hash


def for_dashboard(cfg: StudyConfig, content_hash: str) -> tuple[Estimate, list[str]]:
    """The estimate and its warnings of one study version, computed once per version (3 rollouts
    a task: a dashboard figure, `implied check-study` runs more)."""
    if content_hash not in _DASHBOARD:
        est = estimate(cfg, rollouts=3)
        _DASHBOARD[content_hash] = (est, check(cfg, est))
    return _DASHBOARD[content_hash]
