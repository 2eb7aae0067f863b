"""Derived labels stored as changes: every update's labels are reconstructed exactly (issue 12).

The reference is the old whole-history table: each update recomputed from its stored belief and
history (what `updates.run_update` derived), for one recorded session per live implication model.
The migration's downgrade expands the changes to that table and its upgrade converts it back.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import create_engine, delete, func, select, update
from sqlalchemy.orm import Session

from app.db.models import BeliefSnapshot, DerivedLabel, LearnerUpdate, Step
from app.export import tables
from app.study import beliefs, derived, updates
from tests.admin.conftest import admin_app
from tests.bots import Bot, run_session
from tests.export.conftest import wait_for_updates

STUDY = Path(__file__).parent / "studies" / "test_models.toml"
MODELS = {"fixed", "human", "implied", "no_prior", "implied_knn"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A SQLite study with one finished bot session per implication model, updates done."""
    from tests.conftest import make_settings, migrate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient
    tmp = tmp_path_factory.mktemp("derived")
    url = f"sqlite:///{tmp / 'models.sqlite'}"
    migrate(url)
    with TestClient(admin_app(make_settings(url, tmp, studies=[STUDY]))) as client:
        for seed in range(len(MODELS)):
            run_session(client, "test_models", Bot(np.random.default_rng(seed)))
        wait_for_updates(client)
    engine = create_engine(url)
    with Session(engine) as db:
        whole = _recomputed(db)
    engine.dispose()
    return url, whole


def _recomputed(db: Session) -> dict[int, derived.Labels]:
    """Per done update, its labels of the whole history, recomputed as the server derived them."""
    from app.learning.learner import LearnerConfig

    out = {}
    for upd, n in db.execute(select(LearnerUpdate, Step.n)
                             .join(Step, Step.id == LearnerUpdate.step_id)
                             .where(LearnerUpdate.status == "done")):
        before = db.scalar(select(BeliefSnapshot).where(BeliefSnapshot.update_id == upd.id,
                                                        BeliefSnapshot.phase == "before"))
        options, refs = beliefs.history(db, upd.session_id, upd.block_index, upto_n=n)
        result = updates.compute(LearnerConfig.from_dict(upd.config), options,
                                 beliefs.to_belief(before), before.seed, n)
        out[upd.id] = derived.from_refs(refs, result.labels)
    return out


def _as_of_every_update(db: Session) -> dict[int, derived.Labels]:
    out = {}
    for upd, n in db.execute(select(LearnerUpdate, Step.n)
                             .join(Step, Step.id == LearnerUpdate.step_id)
                             .where(LearnerUpdate.status == "done")):
        out[upd.id] = derived.as_of(db, upd.session_id, upd.block_index, n)
    return out


def _streamed(db: Session) -> dict[int, derived.Labels]:
    ids = list(db.scalars(select(LearnerUpdate.session_id).distinct()))
    return {u["update_id"]: dict(labels) for u, labels, _ in derived.stream(db, ids, batch=7)}


def test_every_update_s_labels_are_reconstructed_for_every_model(recorded):
    url, whole = recorded
    engine = create_engine(url)
    with Session(engine) as db:
        models = set(db.scalars(select(LearnerUpdate.implication).distinct()))
        stored = db.scalar(select(DerivedLabel.id).order_by(DerivedLabel.id.desc()).limit(1))
        assert models == MODELS
        assert _as_of_every_update(db) == whole
        assert _streamed(db) == whole
        full_rows = sum(len(v) for v in whole.values())
        assert stored is not None and db.query(DerivedLabel).count() < full_rows
        revisions = db.scalar(select(func.count()).select_from(DerivedLabel)
                              .join(LearnerUpdate, LearnerUpdate.id == DerivedLabel.update_id)
                              .where(DerivedLabel.step_id != LearnerUpdate.step_id))
        assert revisions > 0  # IMPLIED revised labels of past steps: the fold is exercised
    engine.dispose()


def test_an_update_stored_after_a_later_one_rebases_it(recorded, tmp_path):
    """A retried update stored after its successor: both still fold to their own labels."""
    import shutil

    url, whole = recorded
    copy = tmp_path / "copy.sqlite"
    shutil.copyfile(url.removeprefix("sqlite:///"), copy)
    engine = create_engine(f"sqlite:///{copy}")
    with Session(engine) as db:
        sid = db.scalar(select(LearnerUpdate.session_id).where(
            LearnerUpdate.implication == "implied").limit(1))
        block = list(db.execute(select(LearnerUpdate, Step.n)
                                .join(Step, Step.id == LearnerUpdate.step_id)
                                .where(LearnerUpdate.session_id == sid).order_by(Step.n)))
        ids = [u.id for u, _ in block]
        db.execute(delete(DerivedLabel).where(DerivedLabel.update_id.in_(ids)))
        db.execute(update(LearnerUpdate).where(LearnerUpdate.id.in_(ids)).values(status="pending"))
        first = block[0][0].step_id  # a label of step 0 flips at every update
        labels: dict[int, derived.Labels] = {}
        for i, (u, _) in enumerate(block):
            labels[u.id] = {(first, "robot", "PICK x"): i % 2 == 0, (u.step_id, "human", "y"): True}
            if i != 2:  # absent as of the third update only
                labels[u.id][(first, "human", "gone")] = False
        order = [0, 1, 3, 2, *range(4, len(block))]  # the third update stored after the fourth
        for i in order:
            upd, n = block[i]
            db.execute(update(LearnerUpdate).where(LearnerUpdate.id == upd.id)
                       .values(status="done"))
            derived.store(db, upd, n, labels[upd.id])
        db.commit()
        assert {u.id: derived.as_of(db, sid, u.block_index, n) for u, n in block} == labels
    engine.dispose()


def test_export_final_labels_and_their_history_match_the_whole_history(recorded):
    url, whole = recorded
    engine = create_engine(url)
    with Session(engine) as db:
        sessions = dict(db.execute(select(LearnerUpdate.id, LearnerUpdate.session_id)).all())
        every = tables.build(db, "test_models", derived="all")
        revisions = tables.build(db, "test_models", derived="final")["derived_label_history"]
    engine.dispose()

    def keyed(rows):
        return {(r["update_id"], r["step_id"], r["agent"], r["action_key"]): r["acceptable"]
                for r in rows}

    expected_all = {(u, *k): v for u, labels in whole.items() for k, v in labels.items()}
    history = every["derived_label_history"]
    assert keyed(history) == expected_all and len(history) == len(expected_all)
    last = {}  # per session, its last update (one block per session here)
    for u in whole:
        last[sessions[u]] = max(last.get(sessions[u], 0), u)
    final = every["derived_labels"]
    assert keyed(final) == {k: v for k, v in expected_all.items() if k[0] in last.values()}
    assert len(final) == sum(len(whole[u]) for u in last.values())
    expected_changes, before = {}, {}  # per update: the labels it set, changed or dropped
    for u in sorted(whole):
        previous = before.get(sessions[u], {})
        expected_changes.update({(u, *k): v for k, v in derived.diff(previous, whole[u]).items()})
        before[sessions[u]] = whole[u]
    assert keyed(revisions) == expected_changes and len(revisions) == len(expected_changes)
    assert {r["changed"] for r in revisions} == {True}
    assert {r["changed"] for r in history} == {True, False}


def test_the_migration_expands_and_converts_without_loss(recorded, tmp_path):
    import shutil

    from alembic import command

    from app.commands.migrate import alembic_config

    url, whole = recorded
    copy = tmp_path / "copy.sqlite"
    shutil.copyfile(url.removeprefix("sqlite:///"), copy)
    copy_url = f"sqlite:///{copy}"
    command.downgrade(alembic_config(copy_url), "0002_admin")
    engine = create_engine(copy_url)
    with Session(engine) as db:  # the 0002 layout: every update's labels of the whole history
        old: dict[int, derived.Labels] = {}
        for uid, step_id, agent, key, accepted in db.execute(select(
                DerivedLabel.update_id, DerivedLabel.step_id, DerivedLabel.agent,
                DerivedLabel.action_key, DerivedLabel.accepted)):
            old.setdefault(uid, {})[(step_id, agent, key)] = accepted
    engine.dispose()
    assert {u: v for u, v in old.items()} == {u: v for u, v in whole.items() if v}
    command.upgrade(alembic_config(copy_url), "head")
    engine = create_engine(copy_url)
    with Session(engine) as db:
        assert _as_of_every_update(db) == whole
    engine.dispose()
