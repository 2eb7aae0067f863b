"""`evaluate(release_workers=True)`: joblib's worker processes are gone before the report phase."""

from __future__ import annotations

from joblib.externals.loky import reusable_executor

from app.evaluation.run import evaluate
from tests.evaluation.cohort import cohort


def _alive_workers() -> list:
    executor = reusable_executor._executor
    if executor is None:
        return []
    return [p for p in (executor._processes or {}).values() if p.is_alive()]


def test_release_workers_stops_the_joblib_workers():
    traces = cohort(3)
    kwargs = dict(methods=("fixed", "human"), variants=("both",), taus=(0.5,), n_jobs=2,
                  progress=False, horizon="eval")
    kept = evaluate(traces, **kwargs)
    assert _alive_workers()  # the check can fail: by default the workers stay for reuse
    released = evaluate(traces, **kwargs, release_workers=True)
    assert _alive_workers() == []
    assert released.to_dict()["tables"] == kept.to_dict()["tables"]
