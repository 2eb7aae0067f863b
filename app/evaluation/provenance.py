"""Where a report came from (issue 21 item 9): code version, data snapshot, command, settings.

A reviewer rebuilds a report from this: the code (``git describe`` of the checkout, else the
installed package's version), the data (the database snapshot's time, or the export's), the
exact command line, and the hashes of the learner settings; the study versions and their
config hashes are the report's "Study versions" table (`cohort.versions`).
"""

from __future__ import annotations

import hashlib
import json
import platform
import shlex
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from typing import Any

from app.config import REPO_ROOT

PACKAGE = "implied-study"
LIBRARIES = ("numpy", "scipy", "scikit-learn", "statsmodels")


def package_version(name: str = PACKAGE) -> str | None:
    """The installed version of a distribution, or None."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def git_describe() -> str | None:
    """``git describe --always --dirty --tags`` of the code's checkout, or None (no git)."""
    if not (REPO_ROOT / ".git").exists():
        return None
    try:
        done = subprocess.run(["git", "-C", str(REPO_ROOT), "describe", "--always", "--dirty",
                               "--tags"], capture_output=True, text=True, timeout=10,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return (done.stdout.strip() or None) if done.returncode == 0 else None


def code_version() -> str:
    """The git description when the code is a checkout, else the package version."""
    described = git_describe()
    if described:
        return f"git {described}"
    return f"{PACKAGE} {package_version() or 'unknown version'}"


def settings_hash(settings: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of a settings dict (the learner's base config)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()


def provenance(command: list[str], source: str, snapshot_at: str | None,
               base_config: dict[str, Any], seed: int) -> dict[str, Any]:
    """The report's provenance block (every time UTC, ISO 8601)."""
    return {
        "code_version": code_version(),
        "package_version": package_version(),
        "command": shlex.join(["implied", *command]),
        "source": source,
        "snapshot_at": snapshot_at,
        "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "learner_config_hash": settings_hash(base_config),
        "seed": seed,
        "python": platform.python_version(),
        "libraries": {name: package_version(name) for name in LIBRARIES},
    }
