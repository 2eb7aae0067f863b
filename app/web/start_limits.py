"""Rate limits on session starts (issue 20): per client address and per study, in memory.

1,500 anonymous start + consent calls in 56 s polluted a study and bloated its dashboard. A start
now takes a token from two buckets: the client address's (default 30 at once, 30 a minute after
that) and the study's (default 300 at once, 10 a second after that). A Prolific launch, hundreds
of participants in a second from as many addresses, fits in the study's burst; one address
looping on the start cannot. The address is `app.web.client.client_address` (set the trusted
proxy header behind a reverse proxy, or every visitor shares the proxy's bucket). The buckets
live in the process (each worker its own); a restart refills them, which costs an attacker
nothing they could not get by waiting a minute. 0 in a setting turns that limit off.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

MAX_KEYS = 50_000  # buckets kept; full (idle) ones are dropped past this


@dataclass
class Bucket:
    """A token bucket: `capacity` at once, refilled at `rate` per second."""

    capacity: float
    rate: float
    tokens: float = -1.0
    stamp: float = field(default_factory=time.monotonic)

    def take(self, now: float) -> float:
        """0 when a token was taken, else the seconds until one is there."""
        if self.tokens < 0:
            self.tokens = self.capacity
        self.tokens = min(self.capacity, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens >= 1:
            self.tokens -= 1
            return 0.0
        return (1 - self.tokens) / self.rate if self.rate > 0 else 60.0

    def full(self, now: float) -> bool:
        return self.tokens < 0 or self.tokens + (now - self.stamp) * self.rate >= self.capacity


class StartLimits:
    """The per-address and per-study buckets of one process."""

    def __init__(self, address_burst: int, address_per_minute: float, study_burst: int,
                 study_per_second: float) -> None:
        self._address = (address_burst, address_per_minute / 60.0)
        self._study = (study_burst, study_per_second)
        self._buckets: dict[tuple[str, str], Bucket] = {}
        self._lock = threading.Lock()

    def check(self, study_id: str, address: str | None) -> int:
        """Seconds the start must wait (0: go ahead; nothing is taken from either bucket when
        one refuses, so a refused flood does not drain the study's bucket)."""
        now = time.monotonic()
        with self._lock:
            wait = 0.0
            taken: list[Bucket] = []
            for key, (burst, rate) in ((("a", address or "-"), self._address),
                                       (("s", study_id), self._study)):
                if burst <= 0:
                    continue
                bucket = self._bucket(key, burst, rate, now)
                wait = bucket.take(now)
                if wait:
                    for earlier in taken:  # give back what the first bucket gave
                        earlier.tokens += 1
                    break
                taken.append(bucket)
            return int(wait + 0.999) if wait else 0

    def _bucket(self, key: tuple[str, str], burst: int, rate: float, now: float) -> Bucket:
        bucket = self._buckets.get(key)
        if bucket is None:
            if len(self._buckets) >= MAX_KEYS:
                self._buckets = {k: b for k, b in self._buckets.items() if not b.full(now)}
            bucket = self._buckets[key] = Bucket(float(burst), rate, stamp=now)
        return bucket


def start_limits(app) -> StartLimits:  # noqa: ANN001 (a FastAPI app)
    """The app's limits, made on first use from its settings."""
    state = app.state
    if getattr(state, "start_limits", None) is None:
        s = state.settings  # (a test's stand-in settings may lack them: no limits then)
        names = ("start_burst_per_address", "starts_per_minute_per_address",
                 "start_burst_per_study", "starts_per_second_per_study")
        state.start_limits = StartLimits(*(getattr(s, name, 0) for name in names))
    return state.start_limits
