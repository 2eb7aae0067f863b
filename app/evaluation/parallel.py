"""Where the independent units of simulate / evaluate / power run: joblib here, or a Dask cluster.

Every unit (a participant, a replay, a cohort) is a pure function of its arguments and seed, so
the result does not depend on where it runs. Inside `cluster(address)` joblib's "dask" backend
sends every `Parallel` call to the Dask distributed scheduler at `address` (``tcp://HOST:PORT``;
``--dask-scheduler`` or ``IMPLIED_DASK_SCHEDULER``); dask and distributed are the optional
``[cluster]`` extra. Without an address, joblib's local processes (``n_jobs``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from joblib import Parallel, delayed, parallel_config
from joblib.parallel import get_active_backend
from tqdm import tqdm

ENV_SCHEDULER = "IMPLIED_DASK_SCHEDULER"


def scheduler_address(given: str | None) -> str | None:
    """The flag's address, else the environment's, else None (local); must be tcp://HOST:PORT."""
    address = given or os.environ.get(ENV_SCHEDULER) or None
    if address is not None and not (address.startswith("tcp://") and ":" in address[6:]):
        raise ValueError(f"Dask scheduler address must be tcp://HOST:PORT, got {address!r}")
    return address


@contextmanager
def cluster(address: str | None) -> Iterator[Any]:
    """Run the `Parallel` calls inside on the Dask cluster at `address` (no-op for None)."""
    if address is None:
        yield None
        return
    try:
        # optional dependency
        from distributed import Client
    except ImportError as exc:  # the [cluster] extra is not installed
        raise ValueError("--dask-scheduler needs dask and distributed "
                         "(pip install 'implied-study[cluster]')") from exc
    try:
        client = Client(address, timeout="10s")
    except OSError as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
    try:
        with parallel_config(backend="dask", n_jobs=-1):
            yield client
    finally:
        client.close()


def in_cluster() -> bool:
    """Whether joblib's active backend is Dask (then n_jobs is the cluster's, not ours)."""
    return type(get_active_backend()[0]).__name__ == "DaskDistributedBackend"


def run_jobs(jobs: Sequence[Callable[[], Any]], n_jobs: int = 1, desc: str = "",
             progress: bool = False) -> list[Any]:
    """Run zero-argument callables in parallel, results in job order, with a tqdm bar."""
    if not jobs:
        return []
    workers = -1 if in_cluster() else n_jobs
    results = Parallel(n_jobs=workers, return_as="generator")(delayed(job)() for job in jobs)
    return list(tqdm(results, total=len(jobs), desc=desc, disable=not progress, leave=False))


def runner(n_jobs: int, desc: str, progress: bool) -> Callable[[Sequence[Callable]], list]:
    """`run_jobs` with these settings, for the library functions that take a `runner`."""
    def run(jobs: Sequence[Callable[[], Any]]) -> list[Any]:
        return run_jobs(jobs, n_jobs, desc, progress)

    return run
