"""Where an export lands: a new or empty folder, or one holding only an earlier export's own
files (those its manifest lists). The export is written into a hidden folder beside the target
and swapped in whole when it is complete, so a failed export leaves nothing behind and an
export never mixes with another's files (issue 21: a de-identified export written where an
identified one was must not keep its recruitment ids).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from app.files import DIR_MODE, FILE_MODE

MANIFEST = "manifest.json"
DICTIONARY_FILES = ("data-dictionary.md", "data-dictionary.csv")


class FolderRefused(ValueError):
    """The target folder holds files that are not an earlier export's (nothing was written)."""


def listed_files(manifest: dict) -> set[str]:
    """The files an export's manifest accounts for (older manifests: tables + dictionary)."""
    files = manifest.get("files")
    if files is None:
        files = [f"{name}.{manifest['format']}" for name in manifest.get("tables", {})]
        files += DICTIONARY_FILES
    return {*files, MANIFEST}


def foreign_files(out: Path) -> list[str]:
    """What in `out` is not an earlier export's own (empty: `out` may be replaced)."""
    if not out.exists():
        return []
    if not out.is_dir():
        return [out.name]
    present = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
    if not present:
        return []
    try:
        own = listed_files(json.loads((out / MANIFEST).read_text()))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return present
    return [name for name in present if name not in own]


def check_target(out: Path) -> None:
    """Refuse a target that holds anything but an earlier export (its files are never mixed)."""
    foreign = foreign_files(out)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5
                                          else "")
        raise FolderRefused(
            f"{out} holds files that are not an earlier export's ({shown}); write the export "
            "into a new or empty folder, or into an earlier export's folder (it is replaced)")


@contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A fresh folder beside `out` to write into; on success it replaces `out` whole, on any
    error it is removed (and `out` is left as it was)."""
    out = Path(out)
    check_target(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        yield work
        _swap(work, out)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise


def _private(work: Path) -> None:
    """The export folder 0700 and every file in it 0600, folders below it 0700 (issue 20: an
    export holds every answer, identified ones PROLIFIC_PIDs; the umask's 0644 let any local
    account read a CLI export as it already could not read the zips)."""
    os.chmod(work, DIR_MODE)
    for path in work.rglob("*"):
        if not path.is_symlink():
            os.chmod(path, DIR_MODE if path.is_dir() else FILE_MODE)


def _swap(work: Path, out: Path) -> None:
    """Move the finished export to `out` (an earlier export there is removed after the move)."""
    _private(work)
    check_target(out)  # again: something may have been put there while the export ran
    if not out.exists():
        work.rename(out)
        return
    old = out.with_name(f".{out.name}.old-{uuid.uuid4().hex[:8]}")
    out.rename(old)
    work.rename(out)
    shutil.rmtree(old, ignore_errors=True)
