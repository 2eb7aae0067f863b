"""Rendered media on disk, named by the hash of what determines them: shared by every process.

A still or a clip is a pure function of its cache key (domain, scene and renderer versions, the
state(s), the actions, size, highlights, format, view: `frame_cache_key`, `clip_cache_key`), so
all participants and all server processes (gunicorn workers) on one var dir can serve one render.
Each entry is a file ``<root>/<hh>/<sha256 of the key>``, written to a temporary name and moved
into place with `os.replace` (a reader sees the whole file or none). The store is bounded: past
`max_bytes` the least recently used files (by mtime, refreshed on a hit) are deleted in a
background thread until 90 % of the bound is left. Nothing about a participant is in a key or
in the bytes (the tags name items and agents, "you moved" is the same words for everyone).

A process about to draw a missing entry first claims it: ``<hh>/.claim-<digest>``, made with
O_EXCL, so of two processes missing one key only one draws it; the other waits for the entry
(`RenderPool`, app/render/pool.py). The drawer removes the claim after storing the entry (or
after failing: a waiter then draws); a claim older than `claim_stale` seconds is a drawer that
died, and is taken over.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import threading
import time
from collections.abc import Hashable
from pathlib import Path

log = logging.getLogger(__name__)
PRUNE_TO = 0.9  # a prune leaves this share of max_bytes
CLAIM = ".claim-"  # the prefix of a claim file; stored entries never start with a dot


def key_digest(key: tuple[Hashable, ...]) -> str:
    """The sha256 of the key's canonical JSON (tuples as lists): equal in every process."""
    text = json.dumps(key, separators=(",", ":"), ensure_ascii=False, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class MediaStore:
    """Content-addressed files under `root`, at most about `max_bytes` in all."""

    def __init__(self, root: Path, max_bytes: int = 2 * 2**30,
                 claim_stale: float = 60.0) -> None:
        self.root = Path(root)
        self.max_bytes = max_bytes
        self.claim_stale = claim_stale  # a claim this old is a dead drawer's (render jobs time
        # out after 30 s in the pool, so a live drawer has stored or released by then)
        self.root.mkdir(parents=True, exist_ok=True, mode=0o700)
        self._lock = threading.Lock()
        self._pruning = False
        self.pruner: threading.Thread | None = None  # the last prune's thread
        self._bytes = self._du()  # this process's estimate; other writers are seen at a prune

    def path(self, key: tuple[Hashable, ...]) -> Path:
        digest = key_digest(key)
        return self.root / digest[:2] / digest

    def get(self, key: tuple[Hashable, ...]) -> bytes | None:
        """The stored bytes of `key` (their mtime refreshed: recently used), or None."""
        path = self.path(key)
        try:
            data = path.read_bytes()
            os.utime(path)
        except FileNotFoundError:  # never stored, or pruned meanwhile
            return None
        return data

    def put(self, key: tuple[Hashable, ...], data: bytes) -> None:
        """Store `data` under `key` atomically (a concurrent writer of the same key writes the
        same bytes, so whichever replace comes last is as good)."""
        path = self.path(key)
        path.parent.mkdir(exist_ok=True, mode=0o700)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as out:
                out.write(data)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        with self._lock:
            self._bytes += len(data)
            start = self._bytes > self.max_bytes and not self._pruning
            self._pruning = self._pruning or start
        if start:
            self.pruner = threading.Thread(target=self._prune, name="media-prune", daemon=True)
            self.pruner.start()

    def claim(self, key: tuple[Hashable, ...]) -> bool:
        """Whether this caller may draw `key` now: True when it made the claim file (or took over
        a stale one), False while another caller's claim is fresh. Release it with `release`."""
        path = self._claim_path(key)
        path.parent.mkdir(exist_ok=True, mode=0o700)
        for _ in range(2):  # the second time: after removing a stale claim
            try:
                os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
                return True
            except FileExistsError:
                try:
                    age = time.time() - path.stat().st_mtime
                except FileNotFoundError:  # released meanwhile: try again
                    continue
                if age <= self.claim_stale:
                    return False
                log.warning("media store: taking over a claim %.0f s old (%s)", age, path.name)
                path.unlink(missing_ok=True)
        return False

    def release(self, key: tuple[Hashable, ...]) -> None:
        """Give up the claim on `key` (after storing it, or after failing to draw it)."""
        self._claim_path(key).unlink(missing_ok=True)

    def _claim_path(self, key: tuple[Hashable, ...]) -> Path:
        path = self.path(key)
        return path.with_name(CLAIM + path.name)

    def _files(self) -> list[tuple[float, int, str]]:
        """(mtime, size, path) of every stored file (temporary files and claims left out)."""
        found = []
        for sub in os.scandir(self.root):
            if sub.is_dir():
                for entry in os.scandir(sub.path):
                    if not entry.name.startswith("."):
                        try:
                            st = entry.stat()
                        except FileNotFoundError:
                            continue
                        found.append((st.st_mtime, st.st_size, entry.path))
        return found

    def _du(self) -> int:
        return sum(size for _, size, _ in self._files())

    def _prune(self) -> None:
        """Delete the least recently used files until PRUNE_TO of the bound is left."""
        try:
            files = sorted(self._files())
            total = sum(size for _, size, _ in files)
            for _, size, name in files:
                if total <= PRUNE_TO * self.max_bytes:
                    break
                Path(name).unlink(missing_ok=True)
                total -= size
            with self._lock:
                self._bytes = total
        except OSError:
            log.exception("media store: pruning %s failed", self.root)
        finally:
            with self._lock:
                self._pruning = False

    def __len__(self) -> int:
        return len(self._files())
