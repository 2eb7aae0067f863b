"""A Study A database of simulated participants, built through the flow (benchmarks' input).

Each participant is a `tests.bots.Bot` with a SimulatedHuman (β = 2) walking the whole session
through the JSON API of an in-process app (TestClient; the learner updates run as live), so the
rows are what a real study stores. The build resumes: an existing file keeps its participants and
gets more until it has `participants` completed sessions; a copy is kept at each checkpoint.

    .venv/bin/python bench/study_db.py --participants 60 --db var/bench/study_a.sqlite \
        --checkpoints 18

Two builds may run at once on two files (the machine is shared); ``--merge OTHER`` then drops the
sessions a stopped build left unfinished and copies OTHER's completed sessions (every row, ids
offset) into --db up to --participants.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.bots import Bot, run_session  # noqa: E402

STUDY = ROOT / "studies" / "study_a.toml"


def completed(url: str) -> int:
    """Completed sessions in the database."""
    from sqlalchemy import create_engine, func, select

    from app.db.models import StudySession

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return conn.execute(select(func.count()).select_from(StudySession)
                                .where(StudySession.status == "completed")).scalar_one()
    finally:
        engine.dispose()


def copy_db(source: Path, target: Path) -> None:
    """A consistent copy of a live SQLite database, WAL included (sqlite3 backup API)."""
    import sqlite3

    src, dst = sqlite3.connect(source), sqlite3.connect(target)
    try:
        src.backup(dst)
    finally:
        dst.close()
        src.close()


def keep_first(db: Path, participants: int) -> int:
    """Withdraw every session but the first `participants` completed ones; returns how many."""
    from sqlalchemy import select

    from app.admin.withdraw import withdraw_session
    from app.db.engine import make_engine, make_sessionmaker
    from app.db.models import StudySession

    engine = make_engine(f"sqlite:///{db}")
    try:
        with make_sessionmaker(engine)() as s:
            keep = set(s.scalars(select(StudySession.id).where(StudySession.status == "completed")
                                 .order_by(StudySession.id).limit(participants)))
            drop = [i for i in s.scalars(select(StudySession.id)) if i not in keep]
            for sid in drop:
                withdraw_session(s, sid)
            s.commit()
    finally:
        engine.dispose()
    return len(drop)


def checkpoint_path(db: Path, participants: int) -> Path:
    """Where the copy of the database with `participants` completed sessions is kept."""
    return db.with_name(f"{db.stem}-{participants}{db.suffix}")


def build(db: Path, participants: int, checkpoints: tuple[int, ...] = (), seed: int = 0) -> None:
    """Add simulated participants to `db` until it holds `participants` completed sessions."""
    from app.commands.migrate import upgrade
    from app.config import Settings
    from app.main import create_app

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient
    db.parent.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{db}"
    upgrade(url)
    settings = Settings(_env_file=None, database_url=url, studies=[STUDY], render_pool_size=0,
                        var_dir=db.parent / "var", secret_key="bench", update_processes=0,
                        update_workers=1, update_wait_seconds=60.0)
    have = completed(url)
    with TestClient(create_app(settings)) as client:
        while have < participants:
            start = time.perf_counter()
            run_session(client, "study_a", Bot(np.random.default_rng([seed, have]),
                                               simulated=True), max_pages=5000)
            have += 1
            print(f"participant {have}/{participants}: {time.perf_counter() - start:.1f} s",
                  flush=True)
            if have in checkpoints:
                _wait_for_updates(client)
                copy_db(db, checkpoint_path(db, have))
        _wait_for_updates(client)


def _wait_for_updates(client) -> None:
    from sqlalchemy import func, select

    from app.db.models import LearnerUpdate

    while True:
        with client.app.state.sessionmaker() as s:
            if not s.scalar(select(func.count()).select_from(LearnerUpdate)
                            .where(LearnerUpdate.status.in_(("pending", "running")))):
                return
        time.sleep(0.2)


# tables copied by `merge`, parents first, and how their rows are found from the session ids
_OWNED = {
    "participants": "id IN (SELECT participant_id FROM sessions WHERE id IN ({ids}))",
    "recruitment_ids": "participant_id IN "
                       "(SELECT participant_id FROM sessions WHERE id IN ({ids}))",
    "sessions": "id IN ({ids})",
    **{t: "session_id IN ({ids})" for t in (
        "consents", "demographics", "assignments", "episodes", "steps", "learner_updates",
        "belief_snapshots", "survey_answers", "events")},
    "explicit_feedback": "step_id IN (SELECT id FROM steps WHERE session_id IN ({ids}))",
    "unchosen_labels": "step_id IN (SELECT id FROM steps WHERE session_id IN ({ids}))",
    "derived_labels": "update_id IN (SELECT id FROM learner_updates WHERE session_id IN ({ids}))",
}
_INT_REFS = ("id", "session_id", "episode_id", "step_id", "update_id")


def drop_incomplete(db: Path) -> int:
    """Withdraw sessions a stopped build left unfinished; returns how many."""
    from sqlalchemy import select

    from app.admin.withdraw import withdraw_session
    from app.db.engine import make_engine, make_sessionmaker
    from app.db.models import StudySession

    engine = make_engine(f"sqlite:///{db}")
    try:
        with make_sessionmaker(engine)() as s:
            ids = s.scalars(select(StudySession.id).where(StudySession.status != "completed"))
            ids = list(ids)
            for sid in ids:
                withdraw_session(s, sid)
            s.commit()
    finally:
        engine.dispose()
    return len(ids)


def merge(into: Path, other: Path, sessions: int, offset: int = 10_000_000,
          rename: str = "") -> int:
    """Copy the first `sessions` completed sessions of `other` (all their rows) into `into`.

    Integer ids move by `offset`; with `rename`, participant ids and tokens get it appended
    (copying a database into itself).
    """
    import sqlite3

    con = sqlite3.connect(into)
    try:
        con.execute("ATTACH DATABASE ? AS other", (str(other),))
        ids = [r[0] for r in con.execute(
            "SELECT id FROM other.sessions WHERE status = 'completed' ORDER BY id LIMIT ?",
            (sessions,))]
        versions = dict(con.execute(
            "SELECT o.id, v.id FROM other.study_versions o JOIN study_versions v "
            "ON v.content_hash = o.content_hash AND v.study_id = o.study_id"))
        id_list = ",".join(str(i) for i in ids) or "NULL"
        for table, where in _OWNED.items():
            cols = [r[1] for r in con.execute(f"PRAGMA other.table_info({table})")]
            rows = con.execute(f"SELECT {', '.join(cols)} FROM other.{table} WHERE "
                               + where.format(ids=id_list).replace(" FROM ", " FROM other."))
            out = []
            for row in rows:
                values = dict(zip(cols, row, strict=True))
                for c in _INT_REFS:
                    if c in values and values[c] is not None and table != "participants":
                        values[c] += offset
                if table == "sessions":
                    values["study_version_id"] = versions[values["study_version_id"]]
                for c in ("participant_id", "token") if rename else ():
                    if c in values:
                        values[c] += rename
                if rename and table == "participants":
                    values["id"] += rename
                out.append(tuple(values[c] for c in cols))
            con.executemany(f"INSERT INTO {table} ({', '.join(cols)}) VALUES "
                            f"({', '.join('?' * len(cols))})", out)
        con.commit()
    finally:
        con.close()
    return len(ids)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=60)
    parser.add_argument("--db", type=Path, default=ROOT / "var" / "bench" / "study_a.sqlite")
    parser.add_argument("--checkpoints", type=int, nargs="*", default=[18])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--merge", type=Path, help="finish: copy completed sessions of this "
                        "database into --db until it has --participants (after the builds stop)")
    parser.add_argument("--copy-to", type=int, help="finish: copy the completed sessions once "
                        "more until --db has this many (benchmark rows, labelled as copies)")
    parser.add_argument("--first", type=int, metavar="N", help="write a copy of --db with its "
                        "first N completed sessions to --out")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.first:
        copy_db(args.db, args.out)
        dropped = keep_first(args.out, args.first)
        print(f"{args.out}: {completed(f'sqlite:///{args.out}')} completed ({dropped} dropped)")
        return
    if args.copy_to:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            source = Path(tmp) / "source.sqlite"
            copy_db(args.db, source)
            have = completed(f"sqlite:///{args.db}")
            added = merge(args.db, source, args.copy_to - have, offset=20_000_000, rename="c")
        print(f"copied {added} sessions: {completed(f'sqlite:///{args.db}')} in {args.db}")
        return
    if args.merge:
        dropped = drop_incomplete(args.db) + drop_incomplete(args.merge)
        added = merge(args.db, args.merge, args.participants - completed(f"sqlite:///{args.db}"))
        print(f"dropped {dropped} unfinished sessions, merged {added}: "
              f"{completed(f'sqlite:///{args.db}')} completed in {args.db}")
        return
    build(args.db, args.participants, tuple(args.checkpoints), args.seed)


if __name__ == "__main__":
    main()
