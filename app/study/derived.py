"""IMPLIED's derived labels stored linearly: per update, only the labels that changed (issue 12).

Every learner update relabels the block's whole history (IMPLIED revises labels of past steps as
its classifier learns), so storing each update's labels in full grows as O(steps²) per block. The
store keeps, per update, the (step, agent, action) labels that differ from the block's previous
stored update (`accepted` None: no longer labelled). The labels as of update u are the changes of
the block's updates up to u folded in step order (`as_of`), so every revision stays recoverable.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from itertools import groupby
from typing import Any, Protocol

from sqlalchemy import bindparam, delete, insert, select
from sqlalchemy.orm import Session

from app.db.models import DerivedLabel, LearnerUpdate, Step

Key = tuple[int, str, str]  # (step_id, agent, action_key)
Labels = dict[Key, bool]


def diff(before: Mapping[Key, bool], after: Mapping[Key, bool]) -> dict[Key, bool | None]:
    """The changes that turn `before` into `after` (None: the label is gone)."""
    out: dict[Key, bool | None] = {k: v for k, v in after.items() if before.get(k) != v}
    out.update({k: None for k in before if k not in after})
    return out


def fold(labels: Labels, changes: Iterable[tuple[Key, bool | None]]) -> Labels:
    """Apply `changes` to `labels` in place (and return it)."""
    for key, value in changes:
        if value is None:
            labels.pop(key, None)
        else:
            labels[key] = bool(value)
    return labels


def from_refs(refs: list, labels: list[Mapping[str, Any]]) -> Labels:
    """An update's labels keyed by (step_id, agent, action): `refs` pair with `result.labels`."""
    return {(int(step_id), agent, key): bool(value)
            for (step_id, agent), per in zip(refs, labels, strict=True)
            for key, value in per.items()}


def _changes(db: Session, session_id: int, block: int, upto_n: int | None = None,
             after_n: int | None = None) -> Iterator[tuple[int, int, Key, bool | None]]:
    """(update_id, n, key, accepted) of the block's stored changes, in step order."""
    query = (select(DerivedLabel.update_id, Step.n, DerivedLabel.step_id, DerivedLabel.agent,
                    DerivedLabel.action_key, DerivedLabel.accepted)
             .join(LearnerUpdate, LearnerUpdate.id == DerivedLabel.update_id)
             .join(Step, Step.id == LearnerUpdate.step_id)
             .where(LearnerUpdate.session_id == session_id, LearnerUpdate.block_index == block))
    if upto_n is not None:
        query = query.where(Step.n <= upto_n)
    if after_n is not None:
        query = query.where(Step.n > after_n)
    for uid, n, step_id, agent, key, accepted in db.execute(
            query.order_by(Step.n, DerivedLabel.id)):
        yield uid, n, (step_id, agent, key), accepted


def as_of(db: Session, session_id: int, block: int, n: int) -> Labels:
    """The block's labels as of its last stored update at or before block step `n`."""
    return fold({}, ((key, value) for _, _, key, value in _changes(db, session_id, block, n)))


_LU, _ST, _DL = LearnerUpdate.__table__, Step.__table__, DerivedLabel.__table__
# the block's stored updates other than the one being stored, in step order (built once)
_STORED = (select(_LU.c.id, _ST.c.n).select_from(_LU.join(_ST, _ST.c.id == _LU.c.step_id))
           .where(_LU.c.session_id == bindparam("session_id"),
                  _LU.c.block_index == bindparam("block"), _LU.c.status == "done",
                  _ST.c.n != bindparam("n"))
           .order_by(_ST.c.n))
_DELETE = delete(_DL).where(_DL.c.update_id == bindparam("update_id"))


def _stored_around(db: Session, session_id: int, block: int, n: int
                   ) -> tuple[int | None, tuple[int, int] | None]:
    """(id of the block's last done update before step `n`, (update_id, n) of its first done
    update after `n`), either None when there is none."""
    previous, later = None, None
    for uid, un in db.connection().execute(_STORED, {"session_id": session_id, "block": block,
                                                     "n": n}):
        if un < n:
            previous = uid
        elif later is None:
            later = (uid, un)
    return previous, later


class UpdateRef(Protocol):
    """What `store` needs of an update (a LearnerUpdate row, or its claim)."""

    id: int
    session_id: int
    block_index: int
    implication: str


def _rows(update_id: int, model: str, changes: Mapping[Key, bool | None]) -> list[dict]:
    return [{"update_id": update_id, "step_id": step_id, "model": model, "agent": agent,
             "action_key": key, "accepted": value}
            for (step_id, agent, key), value in sorted(changes.items())]


def store(db: Session, upd: UpdateRef, n: int, labels: Labels,
          known: tuple[int | None, Labels] | None = None) -> int:
    """Store update `upd` (after block step `n`) as its changes; returns the rows written.

    The changes are relative to the labels as of the block's last stored update before `n`;
    `known` (update id, its labels; None: the block's start, no labels) saves reading them when
    that update is still the last one. Updates are normally stored in step order. If a later one
    was stored first (an earlier update failed and was retried), that later update's changes are
    rebased on this one so the fold still gives each update exactly its own labels. Call inside
    the storing transaction.
    """
    previous_id, later = _stored_around(db, upd.session_id, upd.block_index, n)
    if known is not None and known[0] == previous_id:
        previous = known[1]
    elif previous_id is None:  # changes are stored only with a done update
        previous = {}
    else:
        previous = as_of(db, upd.session_id, upd.block_index, n - 1)
    later_labels = as_of(db, upd.session_id, upd.block_index, later[1]) if later else None
    rows = _rows(upd.id, upd.implication, diff(previous, labels))
    conn = db.connection()
    if later is not None:
        conn.execute(_DELETE, {"update_id": later[0]})
        rows += _rows(later[0], upd.implication, diff(labels, later_labels))
    if rows:
        conn.execute(insert(_DL), rows)
    return len(rows)


# --- reading every update's labels (export, migration) ----------------------------------------

def stream(db: Session, session_ids: list[int], batch: int = 2000
           ) -> Iterator[tuple[dict[str, Any], Labels, bool]]:
    """(update, labels as of it, is the block's last update) for every done update, in order.

    `update` holds update_id, step_id, session_id, block_index and model. One pass over the
    stored changes; memory is one block's labels.
    """
    query = (select(LearnerUpdate.id, LearnerUpdate.step_id, LearnerUpdate.session_id,
                    LearnerUpdate.block_index, LearnerUpdate.implication, DerivedLabel.step_id,
                    DerivedLabel.agent, DerivedLabel.action_key, DerivedLabel.accepted)
             .join(Step, Step.id == LearnerUpdate.step_id)
             .outerjoin(DerivedLabel, DerivedLabel.update_id == LearnerUpdate.id)
             .where(LearnerUpdate.session_id.in_(session_ids), LearnerUpdate.status == "done")
             .order_by(LearnerUpdate.session_id, LearnerUpdate.block_index, Step.n,
                       LearnerUpdate.id, DerivedLabel.id)
             .execution_options(yield_per=batch))
    rows = db.execute(query)
    for _block, in_block in groupby(rows, key=lambda r: (r[2], r[3])):
        labels: Labels = {}
        updates = groupby(in_block, key=lambda r: r[0])
        current = next(updates, None)
        while current is not None:
            uid, changes = current
            changes = list(changes)
            head = changes[0]
            fold(labels, [((r[5], r[6], r[7]), r[8]) for r in changes if r[5] is not None])
            following = next(updates, None)
            yield ({"update_id": uid, "step_id": head[1], "session_id": head[2],
                    "block_index": head[3], "model": head[4]}, labels, following is None)
            current = following
