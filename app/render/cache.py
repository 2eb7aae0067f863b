"""A thread-safe LRU of encoded frames keyed by what determines the picture, optionally in front of
a `MediaStore` on disk that every process of the server shares (app/render/store.py)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable, Sequence

from app.domains.base import State
from app.render.store import MediaStore


def frame_key(domain: str, version: str, state: State, width: int, height: int,
              highlight: Sequence[str], fmt: str) -> tuple[Hashable, ...]:
    """(domain, VERSION, state, size, highlight, format): equal keys render equal bytes.

    `version` joins the domain's VERSION and the renderer's, so a changed scene never serves an
    old picture. Only the state's locations matter to the picture (not its recipe or name).
    """
    return (domain, version, state.locations, width, height, tuple(highlight), fmt)


class RenderCache:
    """Least-recently-used frames, bounded by entry count and total bytes; a miss here is looked
    up in `store` (when given) before it counts as a miss, and every put is stored there too."""

    def __init__(self, max_entries: int = 2048, max_bytes: int = 256 * 2**20,
                 store: MediaStore | None = None) -> None:
        self.store = store
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        self._frames: OrderedDict[tuple[Hashable, ...], bytes] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0  # found in memory
        self.store_hits = 0  # found on disk (rendered by this or another process before)
        self.misses = 0

    def get(self, key: tuple[Hashable, ...]) -> bytes | None:
        """The cached frame for `key` (now most recent), or None."""
        with self._lock:
            frame = self._frames.get(key)
            if frame is not None:
                self._frames.move_to_end(key)
                self.hits += 1
                return frame
        frame = self.store.get(key) if self.store is not None else None
        with self._lock:
            if frame is None:
                self.misses += 1
                return None
            self.store_hits += 1
        self._remember(key, frame)
        return frame

    def put(self, key: tuple[Hashable, ...], frame: bytes) -> None:
        """Store `frame` (on disk too), evicting the least recently used entries in memory."""
        if self.store is not None:
            self.store.put(key, frame)
        self._remember(key, frame)

    def _remember(self, key: tuple[Hashable, ...], frame: bytes) -> None:
        with self._lock:
            old = self._frames.pop(key, None)
            self._bytes -= len(old) if old is not None else 0
            self._frames[key] = frame
            self._bytes += len(frame)
            while self._frames and (len(self._frames) > self.max_entries
                                    or self._bytes > self.max_bytes):
                _, evicted = self._frames.popitem(last=False)
                self._bytes -= len(evicted)

    def clear(self) -> None:
        """Forget every frame in memory (tests, or after a scene change in a long-lived process;
        the store's entries are keyed by version, so a changed scene never finds them)."""
        with self._lock:
            self._frames.clear()
            self._bytes = 0

    def __len__(self) -> int:
        return len(self._frames)
