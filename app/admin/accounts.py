"""Account management (``implied users``) and per-study rights.

A password reset, a disable or a delete revokes every login of the account at once, so an old
cookie stops working (401) the moment the command commits.

Study rights (issue 21): a study is named on by the union of its study file's `experimenters`
list (the newest version's) and the grants of `implied users grant`. It is closed (only those
named, and admins, see it) once either names anyone, and as soon as the study file has the list
at all, even `experimenters = []` (admins only): a lab that writes the list never leaves the
study open to every experimenter by accident. With neither, every experimenter sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.admin.auth import Admin, create_user, revoke_logins
from app.db.admin_models import AdminSession, AdminUser, StudyExperimenter
from app.db.base import utcnow
from app.db.models import Study
from app.study.errors import FlowError


def user_by_name(db: Session, username: str) -> AdminUser:
    """The account `username`; KeyError names it when there is none."""
    user = db.scalar(select(AdminUser).where(AdminUser.username == username))
    if user is None:
        raise KeyError(f"no account {username!r}")
    return user


def set_active(db: Session, username: str, active: bool) -> AdminUser:
    """Enable or disable an account; disabling ends its logins."""
    user = user_by_name(db, username)
    user.active = active
    if not active:
        revoke_logins(db, user.id)
    return user


def reset_password(db: Session, username: str, password: str) -> AdminUser:
    """A new password for an existing account; its old logins end."""
    user = user_by_name(db, username)
    return create_user(db, username, password, user.role)  # create_user revokes the logins


def delete_user(db: Session, username: str) -> AdminUser:
    """Remove an account, its logins and its study rights (audit entries keep the name)."""
    user = user_by_name(db, username)
    db.execute(delete(AdminSession).where(AdminSession.user_id == user.id))
    db.execute(delete(StudyExperimenter).where(StudyExperimenter.user_id == user.id))
    db.delete(user)
    db.flush()
    return user


def users(db: Session) -> list[dict]:
    """Every account with its open logins and named studies."""
    now = utcnow()
    open_logins: dict[int, int] = {}
    for row in db.scalars(select(AdminSession).where(AdminSession.revoked_at.is_(None))):
        expires = row.expires_at if row.expires_at.tzinfo else row.expires_at.replace(
            tzinfo=now.tzinfo)
        if expires > now:
            open_logins[row.user_id] = open_logins.get(row.user_id, 0) + 1
    studies: dict[int, list[str]] = {}
    for right in db.scalars(select(StudyExperimenter).order_by(StudyExperimenter.study_id)):
        studies.setdefault(right.user_id, []).append(right.study_id)
    return [{"username": u.username, "role": u.role, "active": u.active,
             "last_login_at": u.last_login_at, "logins": open_logins.get(u.id, 0),
             "studies": studies.get(u.id, [])}
            for u in db.scalars(select(AdminUser).order_by(AdminUser.username))]


def grant(db: Session, username: str, study_id: str, by: str) -> bool:
    """Name an experimenter on a study; False when already named."""
    user = user_by_name(db, username)
    exists = db.scalar(select(StudyExperimenter.id).where(
        StudyExperimenter.study_id == study_id, StudyExperimenter.user_id == user.id))
    if exists is not None:
        return False
    db.add(StudyExperimenter(study_id=study_id, user_id=user.id, granted_by=by))
    db.flush()
    return True


def revoke(db: Session, username: str, study_id: str) -> bool:
    """Take an experimenter off a study; False when not named."""
    user = user_by_name(db, username)
    result = db.execute(delete(StudyExperimenter).where(
        StudyExperimenter.study_id == study_id, StudyExperimenter.user_id == user.id))
    return bool(result.rowcount)


@dataclass(frozen=True)
class Rights:
    """Who is named on a study: by its study file (None: the file has no list) and by grants."""

    in_file: list[str] | None
    granted: list[str]

    @property
    def closed(self) -> bool:
        """Whether only the named experimenters (and admins) see the study."""
        return self.in_file is not None or bool(self.granted)

    @property
    def names(self) -> list[str]:
        """Every username named, sorted."""
        return sorted({*(self.in_file or ()), *self.granted})

    def names_user(self, username: str) -> bool:
        """Whether `username` is named (by the file or a grant)."""
        return username in self.names

    def describe(self) -> str:
        """The dashboard's one line: who is named and where from, or that the study is open."""
        if not self.closed:
            return "none (open to every experimenter)"
        if not self.names:
            return "none: the study file's experimenters = [] closes it to all but admins"
        sources = [f"study file: {', '.join(self.in_file)}" if self.in_file else "",
                   f"granted: {', '.join(self.granted)}" if self.granted else ""]
        return f"{', '.join(self.names)} ({'; '.join(s for s in sources if s)})"


def rights(db: Session, study_id: str) -> Rights:
    """The study file's list and the granted usernames of a study."""
    return Rights(_file_list(db, study_id), named(db, study_id))


def _file_list(db: Session, study_id: str) -> list[str] | None:
    """`experimenters` of the study's newest version (None: no list, or no such study)."""
    # deferred: loads scipy
    from app.study.sessions import latest_config

    try:
        listed = latest_config(db, study_id)[1].experimenters
    except FlowError:
        return None
    return None if listed is None else list(listed)


def named(db: Session, study_id: str) -> list[str]:
    """Usernames granted a study by `implied users grant` (the study file's list aside)."""
    return list(db.scalars(select(AdminUser.username)
                           .join(StudyExperimenter, StudyExperimenter.user_id == AdminUser.id)
                           .where(StudyExperimenter.study_id == study_id)
                           .order_by(AdminUser.username)))


def may_see(db: Session, admin: Admin, study_id: str) -> bool:
    """Admins see every study; an experimenter an open one or one that names them."""
    if admin.role == "admin":
        return True
    named_on = rights(db, study_id)
    return not named_on.closed or named_on.names_user(admin.username)


def hidden_studies(db: Session, admin: Admin) -> set[str]:
    """Study ids the account may not see (none for admins)."""
    if admin.role == "admin":
        return set()

    return {s for s in db.scalars(select(Study.id)) if not may_see(db, admin, s)}
