"""Private files: databases, export zips and key files readable by the server's user only.

Issue 20: the SQLite database and the export zips (identified ones too) were created 0644, so
any local account could copy every answer and PROLIFIC_PID. Folders the server makes are 0700
and these files 0600; folders it did not make (a database in /srv/data, say) keep their mode.
SQLite creates its -wal and -shm files with the database file's mode.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

DIR_MODE = 0o700
FILE_MODE = 0o600


def private_dir(path: Path) -> Path:
    """`path` and any parents it needs, the new ones 0700; an existing folder of ours too."""
    path = Path(path)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    for folder in reversed(missing):
        folder.mkdir(mode=DIR_MODE, exist_ok=True)
        os.chmod(folder, DIR_MODE)  # mkdir's mode is filtered by the umask
    if not missing:
        _tighten(path, DIR_MODE)
    return path


def private_file(path: Path) -> Path:
    """`path` (created empty if missing) with mode 0600 when the server's user owns it."""
    path = Path(path)
    if not path.exists():
        with contextlib.suppress(FileExistsError):
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, FILE_MODE))
    _tighten(path, FILE_MODE)
    return path


def _tighten(path: Path, mode: int) -> None:
    """chmod to `mode` if we own `path` (another user's folder is not ours to change)."""
    with contextlib.suppress(OSError):
        if path.stat().st_uid == os.geteuid():
            os.chmod(path, mode)
