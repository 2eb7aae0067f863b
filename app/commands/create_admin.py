"""``implied create-admin --username U [--role admin|experimenter] [--password-stdin]``."""

from __future__ import annotations

import argparse
import getpass
import sys

from app.admin import audit
from app.config import Settings

HELP = "create an admin or experimenter account (or reset its password and role)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--username, --role, --password-stdin, --url."""
    parser.add_argument("--username", required=True)
    parser.add_argument("--role", choices=("admin", "experimenter"), default="admin")
    parser.add_argument("--password-stdin", action="store_true",
                        help="read the password from the first line of stdin (else prompt)")
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def _password(from_stdin: bool) -> str:
    if from_stdin:
        return sys.stdin.readline().rstrip("\r\n")
    first = getpass.getpass("Password: ")
    if first != getpass.getpass("Repeat password: "):
        raise ValueError("the passwords differ")
    return first


def run(args: argparse.Namespace) -> int:
    """Hash the password (argon2id), store the account, audit it."""
    # deferred: loads argon2, sqlalchemy
    from app.admin.auth import create_user
    from app.db.engine import make_engine, make_sessionmaker

    try:
        password = _password(args.password_stdin)
        engine = make_engine(args.url or Settings().database_url)
        with make_sessionmaker(engine)() as db:
            user = create_user(db, args.username, password, args.role)
            audit.record(db, "cli", "admin", "create_admin", f"user:{user.username}",
                         account_role=user.role)
            db.commit()
        engine.dispose()
    except ValueError as exc:
        print(f"create-admin: {exc}", file=sys.stderr)
        return 2
    print(f"account {args.username!r} ({args.role}) ready")
    return 0
