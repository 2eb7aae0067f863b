"""The database schema's migrations: Alembic's config of this repository and the upgrade to head."""

from __future__ import annotations

from app.config import REPO_ROOT, Settings, ensure_sqlite_dir


def alembic_config(url: str | None = None):
    """Alembic config of this repository (found from any cwd), optionally for `url`."""
    # deferred: loads alembic, sqlalchemy
    from alembic.config import Config

    config = Config(str(REPO_ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(REPO_ROOT / "migrations"))
    if url:
        config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def upgrade(url: str | None = None) -> None:
    """Upgrade `url` (default: the settings' URL) to head."""
    # deferred: loads alembic, sqlalchemy
    from alembic import command

    url = url or Settings().database_url
    ensure_sqlite_dir(url)
    command.upgrade(alembic_config(url), "head")
