"""A study id a command was given: known in the database, or refused naming the known ones.

Every CLI command that takes a study id asks here, so a typo always reads "unknown study 'X';
did you mean 'Y'? known: …" (issue 21), never a later error about missing data. A command that
may run before any server has loaded the study file (`implied users grant`, `lab-token`) can
load it from the configured study files first (`load_if_unknown`).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import Study


class UnknownStudy(ValueError):
    """A study id that is not in the database (the message names the known ones)."""


def unknown_message(study_id: str, known: Iterable[str]) -> str:
    """"unknown study 'X'; did you mean 'Y'? known: a, b" (the hint only for a close match)."""
    known = sorted(known)
    guess = difflib.get_close_matches(study_id, known, n=1)
    hint = f"did you mean {guess[0]!r}? " if guess else ""
    return f"unknown study {study_id!r}; {hint}known: {', '.join(known) or 'none'}"


def known_studies(db: Session) -> list[str]:
    """Every study id in the database, sorted."""
    return list(db.scalars(select(Study.id).order_by(Study.id)))


def require_known(db: Session, study_id: str) -> None:
    """UnknownStudy naming the known studies when `study_id` is not in the database."""
    if db.get(Study, study_id) is None:
        raise UnknownStudy(unknown_message(study_id, known_studies(db)))


def load_if_unknown(db: Session, study_id: str, paths: Iterable[Path]) -> str | None:
    """Load the study file of `study_id` among `paths` when the database has no such study yet
    (as a server's start would: validated, stored as a version); what was done, or None.

    UnknownStudy when it is neither in the database nor in any of the files (their ids count
    among the known). A file that cannot be read or validated stops with its own message.
    """
    # deferred: loads scipy
    from app.study.config import check_study, load_study_file
    from app.study.loading import store_version

    if db.get(Study, study_id) is not None:
        return None
    in_files: dict[str, Path] = {}
    for path in paths:
        config, source, digest = load_study_file(Path(path))
        in_files.setdefault(config.id, Path(path))
        if config.id == study_id:
            check_study(config)
            version = store_version(db, config, source, digest, origin=str(path))
            return (f"loaded study {study_id!r} from {path} (version {version.id}, config "
                    f"{digest[:12]}), as a server's start would")
    raise UnknownStudy(unknown_message(study_id, {*known_studies(db), *in_files}) +
                       f" (looked in the database and in {len(in_files)} study file(s))")

