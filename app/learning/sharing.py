"""Work shared between replays of one recorded trace (issue 12): an identical computation once.

The offline evaluation replays every trace under several methods, variants and τ. Two of the
computations inside are deterministic functions of their data and often repeat across them:
the GP moments of P_learned (the same direct evidence D, hyperparameters and queries give the
same μ, v for IMPLIED, No-Prior, every variant and every τ), and PIE's warm-started refinement
(the same feedback arrays from the same belief give the same samples, e.g. while two methods
still derive the same labels). Inside `shared()` both are memoised by a digest of their inputs;
outside it nothing is cached. Randomised computations (MC moments, cold starts) are never cached.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")
_MEMO: ContextVar[dict | None] = ContextVar("implied_shared_work", default=None)
_HITS: ContextVar[dict | None] = ContextVar("implied_shared_hits", default=None)


@contextmanager
def shared() -> Iterator[dict[str, int]]:
    """Memoise deterministic GP and PIE work in this block; yields hit/miss counts."""
    counts: dict[str, int] = {}
    memo_token, hits_token = _MEMO.set({}), _HITS.set(counts)
    try:
        yield counts
    finally:
        _MEMO.reset(memo_token)
        _HITS.reset(hits_token)


def digest(*parts: Any) -> bytes:
    """A digest of arrays (dtype, shape, bytes) and scalars, in order."""
    h = hashlib.blake2b(digest_size=20)
    for part in parts:
        if isinstance(part, np.ndarray):
            a = np.ascontiguousarray(part)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"|")
    return h.digest()


def memo(kind: str, key: Callable[[], bytes], compute: Callable[[], T]) -> T:
    """`compute()`, or its earlier result for the same `key()` inside `shared()`."""
    cache = _MEMO.get()
    if cache is None:
        return compute()
    full = (kind, key())
    counts = _HITS.get()
    if full in cache:
        counts[f"{kind}_hits"] = counts.get(f"{kind}_hits", 0) + 1
        return cache[full]
    counts[f"{kind}_misses"] = counts.get(f"{kind}_misses", 0) + 1
    cache[full] = result = compute()
    return result
