"""The shared media store: keys hash the same in every process, files appear whole, the bound
is kept by dropping the least recently used, and a memory cache in front of it falls back to it."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from app.domains.base import State
from app.render.cache import RenderCache, frame_key
from app.render.store import MediaStore, key_digest


def key(n: int):
    return frame_key("d", "1/1", State((("a", (f"x{n}",)),)), 16, 16, ("human:x",), "jpeg")


def test_the_key_hashes_alike_in_another_process():
    code = ("from app.domains.base import State; from app.render.cache import frame_key; "
            "from app.render.store import key_digest; "
            "print(key_digest(frame_key('d', '1/1', State((('a', ('x1',)),)), 16, 16, "
            "('human:x',), 'jpeg')))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True, cwd=os.getcwd()).stdout.strip()
    assert other == key_digest(key(1)) and key_digest(key(1)) != key_digest(key(2))


def test_a_stored_entry_is_found_by_another_store_on_the_same_folder(tmp_path):
    MediaStore(tmp_path).put(key(1), b"frame one")
    other = MediaStore(tmp_path)
    assert other.get(key(1)) == b"frame one" and other.get(key(2)) is None
    assert not [p for p in tmp_path.rglob(".tmp-*")]  # written aside, then moved in place


def test_past_the_bound_the_least_recently_used_files_go(tmp_path):
    store = MediaStore(tmp_path, max_bytes=3000)
    for n in range(3):
        store.put(key(n), bytes(900))
        old = time.time() - 100 + n
        os.utime(store.path(key(n)), (old, old))
    assert store.get(key(0)) is not None  # used again: now the most recent
    store.put(key(3), bytes(900))  # 3600 bytes > 3000: prune to 2700
    store.pruner.join()
    assert store.get(key(1)) is None
    assert all(store.get(key(n)) is not None for n in (0, 2, 3))


def test_the_memory_cache_falls_back_to_the_store_and_counts_where_it_found(tmp_path):
    RenderCache(store=MediaStore(tmp_path)).put(key(1), b"one")
    cache = RenderCache(store=MediaStore(tmp_path))
    assert cache.get(key(1)) == b"one" and cache.get(key(1)) == b"one"
    assert cache.get(key(2)) is None
    assert (cache.store_hits, cache.hits, cache.misses) == (1, 1, 1)
