"""``implied migrate [--url URL]``: upgrade the database to the newest Alembic revision."""

from __future__ import annotations

import argparse

from app.config import REPO_ROOT

HELP = "migrate the database (IMPLIED_DATABASE_URL or --url) to the newest schema"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--url overrides IMPLIED_DATABASE_URL."""
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def alembic_config(url: str | None = None):
    """Alembic config of this repository (found from any cwd), optionally for `url`."""
    from alembic.config import Config

    config = Config(str(REPO_ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(REPO_ROOT / "migrations"))
    if url:
        config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def upgrade(url: str | None = None) -> None:
    """Upgrade `url` (default: the settings' URL) to head."""
    from alembic import command

    from app.config import Settings, ensure_sqlite_dir

    url = url or Settings().database_url
    ensure_sqlite_dir(url)
    command.upgrade(alembic_config(url), "head")


def run(args: argparse.Namespace) -> int:
    """Upgrade and say where."""
    upgrade(args.url)
    print("database at head")
    return 0
