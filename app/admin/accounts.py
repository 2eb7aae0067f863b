"""Account management (``implied users``) and per-study rights.

A password reset, a disable or a delete revokes every login of the account at once, so an old
cookie stops working (401) the moment the command commits. A study with no experimenter named on
it is open to every experimenter; once one is named, only the named ones (and admins) see it.
"""

from __future__ import annotations

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.admin.auth import Admin, create_user, revoke_logins
from app.db.admin_models import AdminSession, AdminUser, StudyExperimenter
from app.db.base import utcnow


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


def named(db: Session, study_id: str) -> list[str]:
    """Usernames named on a study (empty: open to every experimenter)."""
    return list(db.scalars(select(AdminUser.username)
                           .join(StudyExperimenter, StudyExperimenter.user_id == AdminUser.id)
                           .where(StudyExperimenter.study_id == study_id)
                           .order_by(AdminUser.username)))


def may_see(db: Session, admin: Admin, study_id: str) -> bool:
    """Admins see every study; an experimenter one that names nobody or names them."""
    if admin.role == "admin":
        return True
    rows = set(db.scalars(select(StudyExperimenter.user_id)
                          .where(StudyExperimenter.study_id == study_id)))
    return not rows or admin.id in rows


def hidden_studies(db: Session, admin: Admin) -> set[str]:
    """Study ids the account may not see (none for admins)."""
    if admin.role == "admin":
        return set()
    restricted: dict[str, set[int]] = {}
    for study_id, user_id in db.execute(select(StudyExperimenter.study_id,
                                               StudyExperimenter.user_id)):
        restricted.setdefault(study_id, set()).add(user_id)
    return {s for s, ids in restricted.items() if admin.id not in ids}
