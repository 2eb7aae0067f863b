"""``implied users list|disable|enable|delete|reset-password|grant|revoke``: manage accounts.

Disabling, deleting or resetting the password of an account ends its existing logins at once.
``grant USER --study ID`` names an experimenter on a study (the study is then closed to every
experimenter not named); ``revoke`` takes the name off again. Every change is audited. A study
file's own ``experimenters = [...]`` list names experimenters too (app.admin.accounts: the union
of both counts). ``grant`` works before any server has loaded the study: it loads the study file
(``--study-file``, or the configured IMPLIED_STUDIES) as a server's start would, and says so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.admin import accounts, audit
from app.commands.create_admin import _password
from app.config import Settings

HELP = "list, disable, enable, delete or reset the password of accounts; per-study rights"
ACTIONS = ("list", "disable", "enable", "delete", "reset-password", "grant", "revoke")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The action, the username, --study (grant/revoke), --password-stdin, --url."""
    parser.add_argument("action", choices=ACTIONS)
    parser.add_argument("username", nargs="?", help="the account (every action but list)")
    parser.add_argument("--study", help="study id (grant, revoke)")
    parser.add_argument("--study-file", action="append", type=Path, default=[], metavar="FILE",
                        help="grant: load the study from this file when no server has yet "
                             "(repeat; the configured study files IMPLIED_STUDIES too)")
    parser.add_argument("--password-stdin", action="store_true",
                        help="reset-password: read the new password from stdin (else prompt)")
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def run(args: argparse.Namespace) -> int:
    """Do the action in one transaction, audited as the CLI."""
    # deferred: loads sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker

    if args.action != "list" and not args.username:
        print(f"users {args.action}: a username is required", file=sys.stderr)
        return 2
    if args.action in ("grant", "revoke") and not args.study:
        print(f"users {args.action}: --study is required", file=sys.stderr)
        return 2
    engine = make_engine(args.url or Settings().database_url)
    try:
        with make_sessionmaker(engine)() as db:
            message = _ACTIONS[args.action](db, args)
            db.commit()
    except (KeyError, ValueError, OSError) as exc:  # UnknownStudy, StudyFileError: one line
        print(f"users {args.action}: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    print(message)
    return 0


def _list(db, args) -> str:
    rows = accounts.users(db)
    lines = [f"{'username':20s} {'role':12s} {'active':6s} {'logins':6s} {'last login (UTC)':19s} "
             "studies"]
    for r in rows:
        last = r["last_login_at"].strftime("%Y-%m-%d %H:%M:%S") if r["last_login_at"] else "-"
        lines.append(f"{r['username']:20s} {r['role']:12s} {'yes' if r['active'] else 'no':6s} "
                     f"{r['logins']:<6d} {last:19s} {', '.join(r['studies']) or '-'}")
    return "\n".join(lines)


def _audit(db, action: str, username: str, **detail) -> None:
    audit.record(db, "cli", "admin", action, f"user:{username}", **detail)


def _disable(db, args) -> str:
    user = accounts.set_active(db, args.username, False)
    _audit(db, "user_disable", user.username)
    return f"account {user.username!r} disabled; its logins ended"


def _enable(db, args) -> str:
    user = accounts.set_active(db, args.username, True)
    _audit(db, "user_enable", user.username)
    return f"account {user.username!r} enabled"


def _delete(db, args) -> str:
    user = accounts.delete_user(db, args.username)
    _audit(db, "user_delete", args.username, account_role=user.role)
    return f"account {args.username!r} deleted; its logins ended"


def _reset(db, args) -> str:
    accounts.user_by_name(db, args.username)  # fail before asking for a password
    user = accounts.reset_password(db, args.username, _password(args.password_stdin))
    _audit(db, "password_reset", user.username)
    return f"password of {user.username!r} reset; its logins ended"


def _grant(db, args) -> str:
    # deferred: loads sqlalchemy
    from app.study.known import load_if_unknown

    loaded = load_if_unknown(db, args.study, [*args.study_file, *Settings().studies])
    added = accounts.grant(db, args.username, args.study, "cli")
    _audit(db, "study_grant", args.username, study=args.study)
    state = "named" if added else "already named"
    return "\n".join([*([loaded] if loaded else []), f"{args.username!r} {state} on "
                       f"{args.study!r}; named: {accounts.rights(db, args.study).describe()}"])


def _revoke(db, args) -> str:
    # deferred: loads sqlalchemy
    from app.study.known import require_known

    require_known(db, args.study)
    removed = accounts.revoke(db, args.username, args.study)
    _audit(db, "study_revoke", args.username, study=args.study)
    rights = accounts.rights(db, args.study)
    state = "taken off" if removed else "was not granted"
    still = (" (still named by the study file's experimenters list)"
             if args.username in (rights.in_file or ()) else "")
    return f"{args.username!r} {state} {args.study!r}{still}; named: {rights.describe()}"


_ACTIONS = {"list": _list, "disable": _disable, "enable": _enable, "delete": _delete,
            "reset-password": _reset, "grant": _grant, "revoke": _revoke}
