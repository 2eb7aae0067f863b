"""Glue between the stored session and the learner facade: beliefs, histories, robot choices.

Seeds follow the learner contract: ``seed_rng(block_seed, purpose, n)`` with purpose 0 the initial
belief, 1 the robot's action at block step n, 2 the update after block step n; the block seed is the
session seed plus the block index, so a belief reset (new block) draws afresh and replays exactly.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from threading import Lock
from typing import Any

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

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
    return BeliefSnapshot(**snapshot_values(belief, session_id, block, phase, seed, update_id))


def snapshot_values(belief: Any, session_id: int, block: int, phase: str, seed: int,
                    update_id: int | None = None) -> dict[str, Any]:
    """The columns of `snapshot_row` (for a Core insert)."""
    return {"session_id": session_id, "block_index": block, "update_id": update_id,
            "phase": phase, "samples": np.asarray(belief.samples, dtype=float).tolist(),
            "estimate": np.asarray(belief.estimate, dtype=float).tolist(),
            "iterations": [int(i) for i in belief.iterations], "seed": seed}


def store_initial(db: Session, session_id: int, block: int, dim: int, seed: int, k: int) -> None:
    """The block's starting belief: `k` N(0, I) draws on the unit sphere from the block seed."""
    belief = initial_belief(dim, seed_rng(seed, PURPOSE_INITIAL_BELIEF), k=k)
    db.add(snapshot_row(belief, session_id, block, "initial", seed))


def to_belief(row: BeliefSnapshot):
    """The learner's Belief from a stored snapshot."""
    return Belief(samples=np.asarray(row.samples, dtype=float),
                  iterations=tuple(int(i) for i in row.iterations))


_ST, _EP = Step.__table__, Episode.__table__
_EF, _UL = ExplicitFeedback.__table__, UnchosenLabel.__table__
_BS, _LU = BeliefSnapshot.__table__, LearnerUpdate.__table__
_NO_LIMIT = 2**31 - 1  # a block step bound that bounds nothing (an SQL INTEGER)
_OF_BLOCK = (_BS.c.session_id == bindparam("session_id"), _BS.c.block_index == bindparam("block"))
_LATEST_AFTER = (
    select(_BS.c.samples, _BS.c.iterations, _BS.c.seed)
    .select_from(_BS.join(_LU, _LU.c.id == _BS.c.update_id).join(_ST, _ST.c.id == _LU.c.step_id))
    .where(*_OF_BLOCK, _BS.c.phase == "after", _ST.c.n < bindparam("before_n"))
    .order_by(_ST.c.n.desc()).limit(1))
_INITIAL = select(_BS.c.samples, _BS.c.iterations, _BS.c.seed).where(
    *_OF_BLOCK, _BS.c.phase == "initial")


def belief_before(db: Session, session_id: int, block: int, before_n: int) -> tuple[Any, int]:
    """(belief, seed) of the block's newest 'after' snapshot of a step < `before_n`, else of
    its initial one (the columns read, not the entity)."""
    conn, params = db.connection(), {"session_id": session_id, "block": block,
                                     "before_n": before_n}
    row = conn.execute(_LATEST_AFTER, params).first() or conn.execute(_INITIAL, params).one()
    return stored_belief(row[0], row[1]), int(row[2])


def stored_belief(samples: list, iterations: list) -> Any:
    """The Belief a snapshot row's `samples` and `iterations` hold (what `to_belief` reads)."""
    return Belief(samples=np.asarray(samples, dtype=float),
                  iterations=tuple(int(i) for i in iterations))


def current(db: Session, session_id: int, block: int):
    """The belief the robot acts on now."""
    return belief_before(db, session_id, block, _NO_LIMIT)[0]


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


_IN_BLOCK = (_EP.c.session_id == bindparam("session_id"), _EP.c.block_index == bindparam("block"),
             _ST.c.n > bindparam("after_n"), _ST.c.n <= bindparam("upto_n"))
# Core statements built once (building one costs more than running it): the evidence columns of
# a block's steps in a range of block steps, with the button press; and their unchosen labels
_EVIDENCE_STEPS = (
    select(_ST.c.id, _ST.c.n, _ST.c.t, _ST.c.robot_action, _ST.c.human_action, _ST.c.state_before,
           _EP.c.domain, _EF.c.accepted)
    .select_from(_ST.join(_EP, _EP.c.id == _ST.c.episode_id)
                 .outerjoin(_EF, _EF.c.step_id == _ST.c.id))
    .where(*_IN_BLOCK).order_by(_ST.c.n))
_EVIDENCE_LABELS = (
    select(_UL.c.step_id, _UL.c.agent, _UL.c.action_key, _UL.c.accepted)
    .select_from(_UL.join(_ST, _ST.c.id == _UL.c.step_id).join(_EP, _EP.c.id == _ST.c.episode_id))
    .where(*_IN_BLOCK))


def history(db: Session, session_id: int, block: int, upto_n: int | None = None,
            after_n: int | None = None):
    """The block's feedback history (list[Options]) and, per Options, (step id, agent);
    optionally only block steps after `after_n` (the rest of a history already read)."""
    options, refs, _ = history_steps(db, session_id, block, upto_n, after_n)
    return options, refs


def history_steps(db: Session, session_id: int, block: int, upto_n: int | None = None,
                  after_n: int | None = None) -> tuple[list, list, list[int]]:
    """`history`, and per Options its block step n (so a cached history can be cut at a step)."""
    params = {"session_id": session_id, "block": block,
              "after_n": -_NO_LIMIT if after_n is None else after_n,
              "upto_n": _NO_LIMIT if upto_n is None else upto_n}
    conn = db.connection()
    rows = conn.execute(_EVIDENCE_STEPS, params).all()
    labels: dict[tuple[int, str], dict[str, bool]] = {}
    if rows:
        for step_id, agent, key, accepted in conn.execute(_EVIDENCE_LABELS, params):
            labels.setdefault((step_id, agent), {})[key] = accepted
    cache = runtime_of(db).options_cache
    options, refs, ns = [], [], []
    for step_id, n, t, robot_action, human_action, state_before, domain, feedback in rows:
        dom, state = get_domain(domain), None
        for agent, chosen, direct in step_evidence(robot_action, feedback, human_action):
            given = labels.get((step_id, agent))
            key = (step_id, agent, direct, tuple(sorted(given.items())) if given else None)
            found = cache.get(key) if cache is not None else None
            if found is None:
                state = state or dom.state_from_dict(state_before)
                found = options_for(dom, state, agent, t, chosen, direct, given)
                if cache is not None:
                    cache.put(key, found)
            options.append(found)
            refs.append((step_id, agent))
            ns.append(n)
    return options, refs, ns


@dataclass(frozen=True)
class BlockState:
    """What a block's next learner update starts from, as of its stored update `update_id`
    (None: the block's start): the feedback history read so far (block steps <= `upto_n`; steps
    never change once stored), that update's 'after' belief and seed, and its derived labels."""

    upto_n: int
    ns: tuple[int, ...]
    options: tuple
    refs: tuple
    update_id: int | None
    belief: Any
    seed: int
    labels: Any  # app.study.derived.Labels as of `update_id` (None: not known)


class OptionsCache:
    """Bounded LRUs of built Options per (step, agent, evidence) and of each block's `BlockState`:
    steps never change once stored, so each update rebuilds only the new step's feedback sets and
    reads only the new step (one cache per app and database)."""

    def __init__(self, maxsize: int = 50_000, blocks: int = 4096,
                 block_options: int = 50_000) -> None:
        self.maxsize = maxsize
        self.max_blocks = blocks
        # a block's state holds its whole history (~2.5 kB per Options in Study A; a block of
        # ~120 steps ~600 kB): the states are bounded by the Options they hold in all, too
        self.max_block_options = block_options
        self._items: OrderedDict = OrderedDict()
        self._blocks: OrderedDict = OrderedDict()
        self._block_options = 0  # Options held by the states in `_blocks`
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

    def block(self, session_id: int, block: int) -> BlockState | None:
        """The block's last remembered state, or None."""
        with self._lock:
            state = self._blocks.get((session_id, block))
            if state is not None:
                self._blocks.move_to_end((session_id, block))
            return state

    def put_block(self, session_id: int, block: int, state: BlockState) -> None:
        """Remember the block's state (a newer one than the remembered, by its history and update:
        two threads may store updates of one block out of order)."""
        with self._lock:
            old = self._blocks.get((session_id, block))
            if old is not None and old.upto_n > state.upto_n:
                return
            self._block_options += len(state.options) - (0 if old is None else len(old.options))
            self._blocks[(session_id, block)] = state
            self._blocks.move_to_end((session_id, block))
            while len(self._blocks) > 1 and (len(self._blocks) > self.max_blocks
                                             or self._block_options > self.max_block_options):
                _, evicted = self._blocks.popitem(last=False)  # the newest state always stays
                self._block_options -= len(evicted.options)


def fit_practice_beta(db: Session, sess: Any, cfg: StudyConfig, ep: Episode) -> dict[str, float]:
    """Fit β_imp and β_exp on the practice block with its known preference (appendix, Study B)."""
    options, _ = history(db, sess.id, ep.block_index)
    fitted = beta.fit_betas(options, np.asarray(ep.true_weights, dtype=float),
                            gamma=cfg.learning.gamma)
    return {"beta_imp": float(fitted["beta_imp"]), "beta_exp": float(fitted["beta_exp"])}
