"""Server settings from the environment / `.env` (prefix ``IMPLIED_``); nothing built at import."""

from __future__ import annotations

import os
import secrets
import tempfile
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.files import private_dir, private_file

REPO_ROOT = Path(__file__).resolve().parent.parent
VAR_DIR = REPO_ROOT / "var"
DB_FILE = "implied.sqlite"  # the default database, in var_dir (IMPLIED_VAR_DIR)


class Settings(BaseSettings):
    """Everything `create_app` needs; tests build their own instance instead of using the env."""

    model_config = SettingsConfigDict(env_prefix="IMPLIED_", env_file=".env", extra="ignore")

    database_url: str = ""  # empty: SQLite at var_dir/implied.sqlite
    # PostgreSQL connections one server process keeps (and opens at most): workers x this must
    # stay below the server's max_connections (docs/server.md)
    db_pool_size: int = Field(default=24, ge=1)
    studies: list[Path] = Field(
        default_factory=lambda: [REPO_ROOT / "studies" / "study_a.toml"],
        description="study config files (TOML) loaded into the DB at start",
    )
    default_study: str | None = None
    secret_key: str | None = None
    render_pool_size: int = 2
    render_nice: int = 0  # render workers' nice increment (docs/rendering.md: clips, speed)
    render_clip_parts: int | None = None  # parts an MP4 clip is split into (None: 2 per worker)
    render_width: int = 1280  # the whole frame; the pages show its table rows (1280x701)
    render_height: int = 960
    # a clip request waits at most this long (then 503: the page keeps its stills; the render
    # goes on into the cache), so no page waits on a queue of clips (issue 26)
    clip_wait_seconds: float = 3.0
    # rendered stills and clips on disk under var_dir/media, shared by every process and
    # participant (app/render/store.py); 0 keeps them in each process's memory only
    media_cache_bytes: int = 2 * 2**30
    max_body_bytes: int = 64 * 1024
    update_workers: int = 4  # threads claiming pending updates (they mostly wait on I/O)
    update_processes: int = 2  # spawned processes computing them (0 = in the worker thread)
    update_wait_seconds: float = 5.0  # bound on the wait for a belief update before acting
    llm_base_url: str | None = None
    llm_model: str = "gemini-3.0-flash"
    llm_api_key: str | None = None
    llm_timeout: float = 30.0
    var_dir: Path = VAR_DIR
    # The client address and scheme come from these headers only when the direct peer is one of
    # `trusted_proxies` (app.web.client); unset, the peer address is the client.
    trusted_proxy_header: str | None = None  # e.g. "X-Forwarded-For" (its right-most entry)
    trusted_proxy_proto_header: str = "X-Forwarded-Proto"
    trusted_proxies: list[str] = Field(default_factory=lambda: ["127.0.0.1", "::1"])
    access_log_client_addresses: bool = False  # off: "-" instead of the client's address
    access_log_query_strings: bool = False  # off: paths only (the study link carries the PID)
    # session starts (app.web.start_limits; 0 = no limit): a launch fits, a loop does not
    start_burst_per_address: int = 30
    starts_per_minute_per_address: float = 30.0
    start_burst_per_study: int = 300
    starts_per_second_per_study: float = 10.0

    @model_validator(mode="after")
    def _default_database(self) -> Settings:
        """The default SQLite database lives in `var_dir` (IMPLIED_VAR_DIR moves it too)."""
        if not self.database_url:
            self.database_url = f"sqlite:///{Path(self.var_dir) / DB_FILE}"
        return self

    def resolved_secret_key(self) -> str:
        """The configured secret, else one generated once and kept in `var_dir/secret_key`.

        Several processes may start at once on a fresh `var_dir`: the key is written to a private
        temporary file and hard-linked into place, so exactly one key wins and nobody reads a
        half-written file. An empty key file is an error, never an empty signing key.
        """
        if self.secret_key:
            return self.secret_key

        private_dir(self.var_dir)
        path = self.var_dir / "secret_key"
        if not path.exists():
            _create_once(path, secrets.token_urlsafe(48))
        private_file(path)
        key = path.read_text().strip()
        if not key:
            raise RuntimeError(f"{path} is empty: delete it (a new key is generated) or set "
                               "IMPLIED_SECRET_KEY")
        return key


def _create_once(path: Path, text: str) -> None:
    """Write `text` to `path` (mode 0600) unless another process creates it first."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")  # mode 0600
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass  # another process linked its key first; use that one
        except OSError:  # a filesystem without hard links: an exclusive rename-free create
            try:
                out = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
            except FileExistsError:
                return
            with os.fdopen(out, "w") as f:
                f.write(text)
    finally:
        os.unlink(tmp)


def ensure_sqlite_dir(url: str) -> None:
    """Create the directory (0700 when new) and the file (0600) of a file-backed SQLite URL, so
    the first connect succeeds and nobody else can read the database (app.files)."""
    prefix = "sqlite:///"
    if url.startswith(prefix) and ":memory:" not in url:
        path = Path(url[len(prefix) :].split("?", 1)[0])
        if not path.parent.exists():
            private_dir(path.parent)
        private_file(path)

