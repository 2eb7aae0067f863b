"""``implied migrate [--url URL]``: upgrade the database to the newest Alembic revision."""

from __future__ import annotations

import argparse

from app.db.schema import alembic_config, upgrade

__all__ = ["alembic_config", "upgrade"]  # the CLI's names for them (tests and scripts use these)

HELP = "migrate the database (IMPLIED_DATABASE_URL or --url) to the newest schema"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--url overrides IMPLIED_DATABASE_URL."""
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def run(args: argparse.Namespace) -> int:
    """Upgrade and say where."""
    upgrade(args.url)
    print("database at head")
    return 0
