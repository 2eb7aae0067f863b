"""Shared fixtures: a migrated database on SQLite and PostgreSQL, an app client on it.

``db_url`` is parametrised over ``sqlite`` (a temp file) and ``postgresql`` (a fresh database per
test module and xdist worker, created on the server named by ``IMPLIED_TEST_POSTGRES_URL`` and
dropped afterwards; skipped only when that variable is unset).
"""

from __future__ import annotations

import itertools
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

with warnings.catch_warnings():  # Starlette 1.x deprecates httpx-based TestClient (only warning)
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

SERVER_STUDIES = Path(__file__).parent / "server" / "studies"
_counter = itertools.count()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests that render with MuJoCo (tests/render/, any test using a `gl` fixture: pictures
    and clips) are marked `render`, so the fast tier (scripts/test.sh --fast) can leave them out."""
    for item in items:
        if "gl" in getattr(item, "fixturenames", ()) or item.nodeid.startswith("tests/render/"):
            item.add_marker(pytest.mark.render)


def _postgres_admin_url() -> str | None:
    return os.environ.get("IMPLIED_TEST_POSTGRES_URL")


def _fresh_postgres_db(admin_url: str, name: str, template: str | None = None) -> str:
    from sqlalchemy import create_engine, text

    engine = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        clause = f' TEMPLATE "{template}"' if template else ""
        conn.execute(text(f'CREATE DATABASE "{name}"{clause}'))
    engine.dispose()
    return _url_of(admin_url, name)


def _drop_postgres_db(admin_url: str, name: str) -> None:
    from sqlalchemy import create_engine, text

    engine = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    engine.dispose()


def _test_postgres_db(template: str | None = None) -> Iterator[str]:
    """A PostgreSQL database of its own for one test (skip when no server is configured)."""
    admin = _postgres_admin_url()
    if not admin:
        pytest.skip("IMPLIED_TEST_POSTGRES_URL is not set")
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw")
    name = f"implied_{worker}_{os.getpid()}_{next(_counter)}"
    url = _fresh_postgres_db(admin, name, template=template)
    try:
        yield url
    finally:
        _drop_postgres_db(admin, name)


def migrate(url: str) -> None:
    """Upgrade `url` to head with the project's Alembic scripts."""
    from app.commands.migrate import upgrade

    upgrade(url)


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def empty_db_url(request, tmp_path) -> Iterator[str]:
    """An empty database (not migrated) on each backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'implied.sqlite'}"
        return
    yield from _test_postgres_db()


@pytest.fixture(scope="session")
def _migrated_templates(tmp_path_factory) -> Iterator[dict[str, str]]:
    """One migrated database per backend and worker, copied for each test (fast on both)."""
    import shutil

    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw")
    sqlite_path = tmp_path_factory.mktemp("template") / "template.sqlite"
    made: dict[str, str] = {"sqlite": str(sqlite_path)}
    migrate(f"sqlite:///{sqlite_path}")
    admin = _postgres_admin_url()
    name = f"implied_template_{worker}_{os.getpid()}"
    if admin:
        _fresh_postgres_db(admin, name)
        migrate(_url_of(admin, name))
        made["postgresql"] = name
    try:
        yield made
    finally:
        if admin:
            _drop_postgres_db(admin, name)
        shutil.rmtree(sqlite_path.parent, ignore_errors=True)


def _url_of(admin_url: str, name: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(admin_url).set(database=name).render_as_string(hide_password=False)


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request, tmp_path, _migrated_templates) -> Iterator[str]:
    """A database migrated to head, on SQLite and on PostgreSQL (fresh copy per test)."""
    if request.param == "sqlite":
        import shutil

        path = tmp_path / "implied.sqlite"
        shutil.copyfile(_migrated_templates["sqlite"], path)
        yield f"sqlite:///{path}"
        return
    yield from _test_postgres_db(template=_migrated_templates.get("postgresql"))


def available_test_studies() -> list[Path]:
    """The short test studies, each checked: one whose domain does not load fails the run."""
    from app.study.config import check_domains, load_study_file

    found = sorted(SERVER_STUDIES.glob("*.toml"))
    for path in found:
        check_domains(load_study_file(path)[0])
    return found


def make_settings(db_url: str, tmp_path: Path, studies: list[Path] | None = None, **overrides):
    """Settings for a test app: its own DB, the short test studies, no render pool."""
    from app.config import Settings

    values = dict(
        database_url=db_url,
        studies=studies or available_test_studies(),
        render_pool_size=0, var_dir=tmp_path / "var", secret_key="test-secret",
        update_wait_seconds=5.0, update_processes=0,
        start_burst_per_address=0, start_burst_per_study=0,  # one test client starts them all
        clip_wait_seconds=600.0,  # a loaded machine renders slowly (the bound has its own test)
    )
    values.update(overrides)
    return Settings(_env_file=None, **values)


@pytest.fixture
def app_settings(db_url, tmp_path):
    """Settings of the `app_client` app (tests may copy them with overrides)."""
    return make_settings(db_url, tmp_path)


@pytest.fixture
def app_client(app_settings):
    """A TestClient on a fresh, migrated DB with the test studies loaded (lifespan running)."""
    from app.main import create_app

    with TestClient(create_app(app_settings)) as client:
        yield client
