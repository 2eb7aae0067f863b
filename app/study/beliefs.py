"""Glue between the stored session and the learner facade: beliefs, histories, robot choices.

Seeds follow the learner contract: ``seed_rng(block_seed, purpose, n)`` with purpose 0 the initial
belief, 1 the robot's action at block step n, 2 the update after block step n; the block seed is the
session seed plus the block index, so a belief reset (new block) draws afresh and replays exactly.
"""

from __future__ import annotations

from collections import OrderedDict
from threading import Lock
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, defer

from app.db.models import (
    BeliefSnapshot,
    Episode,
    ExplicitFeedback,
    LearnerUpdate,
    Step,
    UnchosenLabel,
)
from app.domains import get_domain
from app.learning import beta
from app.learning.evidence import action_arrays, options_for, step_evidence
from app.learning.learner import Belief, LearnerConfig, initial_belief
from app.learning.policy import (
    PURPOSE_INITIAL_BELIEF,
    PURPOSE_ROBOT_ACTION,
    robot_policy,
    sample_action,
    seed_rng,
)
from app.study.config import StudyConfig
from app.study.runtime import runtime_of


def block_seed(session_seed: int, block_index: int) -> int:
    """The seed of one belief scope (block) of a session."""
    return int(session_seed) + int(block_index)


def learner_config(cfg: StudyConfig, sess: Any, block: dict[str, Any]):
    """LearnerConfig of a block: the study table, the condition's model, β fitted in practice."""
    values = cfg.learning.model_dump()
    values["implication"] = block["implication"]
    if sess.fitted_beta and not block["practice"]:
        values.update({k: float(v) for k, v in sess.fitted_beta.items()
                       if k in ("beta_imp", "beta_exp")})
    return LearnerConfig.from_dict(values)


def snapshot_row(belief: Any, session_id: int, block: int, phase: str, seed: int,
                 update_id: int | None = None) -> BeliefSnapshot:
    """A BeliefSnapshot row holding `belief`."""
    return BeliefSnapshot(
        session_id=session_id, block_index=block, update_id=update_id, phase=phase,
        samples=np.asarray(belief.samples, dtype=float).tolist(),
        estimate=np.asarray(belief.estimate, dtype=float).tolist(),
        iterations=[int(i) for i in belief.iterations], seed=seed,
    )


def store_initial(db: Session, session_id: int, block: int, dim: int, seed: int, k: int) -> None:
    """The block's starting belief: `k` N(0, I) draws on the unit sphere from the block seed."""
    belief = initial_belief(dim, seed_rng(seed, PURPOSE_INITIAL_BELIEF), k=k)
    db.add(snapshot_row(belief, session_id, block, "initial", seed))


def to_belief(row: BeliefSnapshot):
    """The learner's Belief from a stored snapshot."""
    return Belief(samples=np.asarray(row.samples, dtype=float),
                  iterations=tuple(int(i) for i in row.iterations))


def latest_snapshot(db: Session, session_id: int, block: int,
                    before_n: int | None = None) -> BeliefSnapshot:
    """The newest 'after' snapshot of the block (steps < before_n), else its initial one."""
    query = (
        select(BeliefSnapshot)
        .join(LearnerUpdate, LearnerUpdate.id == BeliefSnapshot.update_id)
        .join(Step, Step.id == LearnerUpdate.step_id)
        .where(BeliefSnapshot.session_id == session_id, BeliefSnapshot.block_index == block,
               BeliefSnapshot.phase == "after")
    )
    if before_n is not None:
        query = query.where(Step.n < before_n)
    row = db.scalars(query.order_by(Step.n.desc()).limit(1)).first()
    if row is None:
        row = db.scalars(select(BeliefSnapshot).where(
            BeliefSnapshot.session_id == session_id, BeliefSnapshot.block_index == block,
            BeliefSnapshot.phase == "initial")).one()
    return row


def current(db: Session, session_id: int, block: int):
    """The belief the robot acts on now."""
    return to_belief(latest_snapshot(db, session_id, block))


def robot_choice(dom: Any, state: Any, lcfg: Any, belief: Any, seed: int, n: int) -> dict:
    """Sample the robot's action from π_R ∝ exp(β_R (R_goal + γ ŵ·φ_R)) (spec-notes)."""
    actions, r_goal, phi = action_arrays(dom, state, "robot")
    keys = [a.key for a in actions]
    probs = robot_policy(lcfg, r_goal, phi, np.asarray(belief.estimate))
    index = sample_action(probs, seed_rng(seed, PURPOSE_ROBOT_ACTION, n))
    return {"key": keys[index], "keys": keys, "probs": [float(p) for p in probs]}


def practice_weights(dom: Any, weights: dict[str, float]) -> np.ndarray:
    """The practice preference as a unit vector over the domain's features."""
    vector = np.array([weights.get(name, 0.0) for name in dom.feature_names], dtype=float)
    return vector / np.linalg.norm(vector)


def block_steps(db: Session, session_id: int, block: int, upto_n: int | None = None,
                after_n: int | None = None) -> list:
    """(episode, step) rows of a block in order, optionally up to block step `upto_n` and after
    block step `after_n`."""
    heavy = (Step.state_before, Step.state_after, Step.robot_probs, Step.robot_feasible,
             Step.human_feasible, Step.belief_estimate)  # JSON parsed only when needed
    query = (select(Episode, Step).join(Step, Step.episode_id == Episode.id)
             .options(*(defer(c) for c in heavy),
                      defer(Episode.initial_state), defer(Episode.current_state))
             .where(Episode.session_id == session_id, Episode.block_index == block))
    if upto_n is not None:
        query = query.where(Step.n <= upto_n)
    if after_n is not None:
        query = query.where(Step.n > after_n)
    return [tuple(row) for row in db.execute(query.order_by(Step.n)).all()]


def history(db: Session, session_id: int, block: int, upto_n: int | None = None,
            after_n: int | None = None):
    """The block's feedback history (list[Options]) and, per Options, (step id, agent);
    optionally only block steps after `after_n` (the rest of a history already read)."""
    rows = block_steps(db, session_id, block, upto_n, after_n)
    step_ids = [s.id for _, s in rows]
    feedback = dict(db.execute(select(ExplicitFeedback.step_id, ExplicitFeedback.accepted)
                               .where(ExplicitFeedback.step_id.in_(step_ids))).all())
    labels: dict[tuple[int, str], dict[str, bool]] = {}
    for step_id, agent, key, accepted in db.execute(
            select(UnchosenLabel.step_id, UnchosenLabel.agent, UnchosenLabel.action_key,
                   UnchosenLabel.accepted).where(UnchosenLabel.step_id.in_(step_ids))):
        labels.setdefault((step_id, agent), {})[key] = accepted
    cache = runtime_of(db).options_cache
    options, refs = [], []
    for ep, step in rows:
        dom, state = get_domain(ep.domain), None
        for agent, chosen, direct in step_evidence(step.robot_action, feedback.get(step.id),
                                                   step.human_action):
            given = labels.get((step.id, agent))
            key = (step.id, agent, direct, tuple(sorted(given.items())) if given else None)
            found = cache.get(key) if cache is not None else None
            if found is None:
                state = state or dom.state_from_dict(step.state_before)
                found = options_for(dom, state, agent, step.t, chosen, direct, given)
                if cache is not None:
                    cache.put(key, found)
            options.append(found)
            refs.append((step.id, agent))
    return options, refs


class OptionsCache:
    """Bounded LRU of built Options per (step, agent, evidence): steps never change once stored,
    so each update rebuilds only the new step's feedback sets (one cache per app and database)."""

    def __init__(self, maxsize: int = 50_000) -> None:
        self.maxsize = maxsize
        self._items: OrderedDict = OrderedDict()
        self._lock = Lock()

    def get(self, key: tuple) -> Any:
        """The cached Options, or None."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        return None

    def put(self, key: tuple, value: Any) -> None:
        """Remember `value`, dropping the least recently used entry when full."""
        with self._lock:
            self._items[key] = value
            if len(self._items) > self.maxsize:
                self._items.popitem(last=False)


def fit_practice_beta(db: Session, sess: Any, cfg: StudyConfig, ep: Episode) -> dict[str, float]:
    """Fit β_imp and β_exp on the practice block with its known preference (appendix, Study B)."""
    options, _ = history(db, sess.id, ep.block_index)
    fitted = beta.fit_betas(options, np.asarray(ep.true_weights, dtype=float),
                            gamma=cfg.learning.gamma)
    return {"beta_imp": float(fitted["beta_imp"]), "beta_exp": float(fitted["beta_exp"])}
