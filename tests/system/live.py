"""A real study server in a subprocess for system tests: free port, temp DB, env, kill -9, restart.

``LiveServer`` runs ``uvicorn --factory app.main:create_app`` (one worker, the SQLite set-up) or
gunicorn with uvicorn workers (PostgreSQL), configured only through ``IMPLIED_*`` environment
variables, in its own process group so SIGKILL takes the workers with it.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
VENV_BIN = Path(sys.executable).parent
STUDIES = Path(__file__).parent / "studies"
TINY_STUDY = STUDIES / "sys_a.toml"
TINY_STUDY_ID = "sys_a"
SECRET = "system-test-secret-0123456789abcdef"
_names = itertools.count()


def free_port() -> int:
    """A TCP port on loopback nobody listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def migrate(url: str) -> None:
    """Upgrade `url` to head in a child process (Alembic's logging set-up stays out of pytest)."""
    subprocess.run([str(VENV_BIN / "implied"), "migrate", "--url", url], check=True,
                   capture_output=True, cwd=REPO, env=_base_env())


def postgres_admin_url() -> str | None:
    """The server named by IMPLIED_TEST_POSTGRES_URL (None: PostgreSQL tests skip)."""
    return os.environ.get("IMPLIED_TEST_POSTGRES_URL")


@contextmanager
def fresh_postgres(prefix: str = "implied_sys") -> Iterator[str]:
    """A new, empty PostgreSQL database for one test, dropped afterwards."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    admin_url = postgres_admin_url()
    assert admin_url, "IMPLIED_TEST_POSTGRES_URL is not set"
    name = f"{prefix}_{os.getpid()}_{next(_names)}"
    engine = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        yield make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with engine.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        engine.dispose()


def _base_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMPLIED_")}
    env.setdefault("MUJOCO_GL", "egl")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


class LiveServer:
    """One server process (group) on a free loopback port; `kill()` is SIGKILL, `start()` again."""

    def __init__(self, db_url: str, workdir: Path, studies: list[Path] | None = None,
                 workers: int = 1, extra_env: dict[str, str] | None = None,
                 factory: str = "app.main:create_app") -> None:
        self.db_url = db_url
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.studies = studies or [TINY_STUDY]
        self.workers = workers
        self.extra_env = extra_env or {}
        self.factory = factory
        self.port = free_port()
        self.proc: subprocess.Popen | None = None
        self.starts = 0
        self.log_path = self.workdir / "server.log"

    @property
    def url(self) -> str:
        """Base URL (no trailing slash)."""
        return f"http://127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        """The server's whole configuration, as ``IMPLIED_*`` variables."""
        env = _base_env()
        env.update({
            "IMPLIED_DATABASE_URL": self.db_url,
            "IMPLIED_STUDIES": json.dumps([str(p) for p in self.studies]),
            "IMPLIED_SECRET_KEY": SECRET,
            "IMPLIED_RENDER_POOL_SIZE": "0",
            "IMPLIED_RENDER_WIDTH": "320",
            "IMPLIED_RENDER_HEIGHT": "240",
            "IMPLIED_VAR_DIR": str(self.workdir / "var"),
            "IMPLIED_PUBLIC_BASE_URL": self.url,
            # every simulated participant comes from 127.0.0.1: no start limits unless a test
            # (bench/start_flood.py) turns them on
            "IMPLIED_START_BURST_PER_ADDRESS": "0",
            "IMPLIED_START_BURST_PER_STUDY": "0",
            "IMPLIED_CLIP_WAIT_SECONDS": "600",  # a loaded test machine renders clips slowly
        })
        env.update(self.extra_env)
        return env

    def command(self) -> list[str]:
        """uvicorn for one worker, gunicorn + uvicorn workers for more."""
        if self.workers == 1:
            return [str(VENV_BIN / "uvicorn"), "--factory", self.factory,
                    "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning",
                    "--no-access-log"]
        return [str(VENV_BIN / "gunicorn"), f"{self.factory}()", "-k",
                "uvicorn.workers.UvicornWorker", "-w", str(self.workers), "-b",
                f"127.0.0.1:{self.port}", "--log-level", "warning", "--graceful-timeout", "5",
                "--timeout", "120"]

    def start(self, timeout: float = 60.0) -> LiveServer:
        """Start the process and wait until /healthz reports the database ok."""
        assert self.proc is None or self.proc.poll() is not None, "already running"
        log = self.log_path.open("ab")
        log.write(f"\n--- start {self.starts} ---\n".encode())
        log.flush()
        self.proc = subprocess.Popen(self.command(), cwd=self.workdir, env=self.env(),
                                     stdout=log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        log.close()
        self.starts += 1
        self._wait_healthy(timeout)
        return self

    def _wait_healthy(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                response = httpx.get(f"{self.url}/healthz", timeout=2.0)
                if response.status_code in (200, 503) and response.json().get("db") == "ok":
                    return
            except (httpx.HTTPError, ValueError):
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server not healthy within {timeout} s:\n{self.log()}")

    def kill(self) -> None:
        """SIGKILL the whole process group (gunicorn master and workers) and reap it."""
        if self.proc is None or self.proc.poll() is not None:
            return
        with suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> None:
        """SIGTERM (graceful), SIGKILL after 10 s."""
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.kill()
        except ProcessLookupError:
            pass

    def restart(self) -> None:
        """kill -9 then start again on the same port and DB."""
        self.kill()
        self.start()

    def log(self, tail: int = 4000) -> str:
        """The end of the server's output (for assertion messages)."""
        try:
            return self.log_path.read_text(errors="replace")[-tail:]
        except FileNotFoundError:
            return ""

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextmanager
def sqlite_server(tmp_path: Path, **kwargs) -> Iterator[LiveServer]:
    """A migrated temp SQLite DB and one uvicorn worker on it (IMPLIED_TEST_APP_FACTORY may name
    another ``module:factory`` importable from the server's directory, for local experiments)."""
    url = f"sqlite:///{tmp_path / 'live.sqlite'}"
    migrate(url)
    if os.environ.get("IMPLIED_TEST_APP_FACTORY"):
        kwargs.setdefault("factory", os.environ["IMPLIED_TEST_APP_FACTORY"])
    with LiveServer(url, tmp_path / "server", **kwargs) as server:
        yield server


def preload_studies(url: str, studies: list[Path]) -> None:
    """Store the study versions before the server starts, as a first one-worker start would."""
    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    from app.study.loading import load_studies

    engine = create_engine(url)
    try:
        with Session(engine) as db:
            load_studies(db, studies)
    finally:
        engine.dispose()


@contextmanager
def postgres_server(tmp_path: Path, workers: int = 2, preload: bool = True,
                    **kwargs) -> Iterator[LiveServer]:
    """A fresh migrated PostgreSQL DB and gunicorn with `workers` uvicorn workers on it.

    `preload` stores the studies first, so the workers' simultaneous first start does not race
    on inserting them (test_fresh_database_boots_with_many_workers covers that race itself)."""
    with fresh_postgres() as url:
        migrate(url)
        if preload:
            preload_studies(url, kwargs.get("studies") or [TINY_STUDY])
        with LiveServer(url, tmp_path / "server", workers=workers, **kwargs) as server:
            yield server


def create_admin(db_url: str, username: str, password: str, role: str = "admin") -> None:
    """An account made the way a lab makes one: ``implied create-admin --password-stdin``."""
    subprocess.run([str(VENV_BIN / "implied"), "create-admin", "--username", username,
                    "--role", role, "--password-stdin", "--url", db_url],
                   input=f"{password}\n", text=True, check=True, capture_output=True,
                   cwd=REPO, env=_base_env())
