"""Dask: simulate and power give byte-identical results on a real LocalCluster and locally."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main

distributed = pytest.importorskip("distributed")

SIMULATE = ["simulate", "--domain", "block_sorting", "--participants", "2", "--episodes", "1",
            "--seed", "5", "--max-steps", "3", "--methods", "fixed,implied", "--quiet"]
POWER = ["power", "--domain", "block_sorting", "--sizes", "2", "--episodes", "2",
         "--design", "between", "--methods", "fixed,human", "--cohorts", "2", "--max-steps", "3",
         "--seed", "1", "--quiet"]


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:  # a free port, not 8787
        yield cluster.scheduler_address


def test_simulate_on_a_cluster_equals_the_local_run(scheduler: str, tmp_path: Path) -> None:
    local, remote = tmp_path / "local.json", tmp_path / "dask.json"
    assert main([*SIMULATE, "--out", str(local)]) == 0
    assert main([*SIMULATE, "--dask-scheduler", scheduler, "--out", str(remote)]) == 0
    assert local.read_bytes() == remote.read_bytes()


def test_power_on_a_cluster_from_the_environment_equals_the_local_run(
        scheduler: str, tmp_path: Path, monkeypatch) -> None:
    assert main([*POWER, "--n-jobs", "2", "--out", str(tmp_path / "local")]) == 0
    monkeypatch.setenv("IMPLIED_DASK_SCHEDULER", scheduler)
    assert main([*POWER, "--out", str(tmp_path / "dask")]) == 0
    local = (tmp_path / "local" / "power.json").read_bytes()
    assert local == (tmp_path / "dask" / "power.json").read_bytes()
    assert (tmp_path / "dask" / "power.svg").read_bytes() == (
        tmp_path / "local" / "power.svg").read_bytes()


def test_an_unreachable_scheduler_exits_2(capsys) -> None:
    assert main([*POWER, "--dask-scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err


def test_evaluate_on_a_cluster_equals_the_local_run(scheduler: str) -> None:
    import json

    from app.evaluation.parallel import cluster
    from app.evaluation.report import _clean
    from app.evaluation.run import evaluate
    from app.learning.learner import LearnerConfig
    from tests.evaluation.cohort import cohort

    traces = cohort(3, episodes=("1",), max_steps=3)
    kwargs = {"methods": ("fixed", "human"), "base": LearnerConfig(max_iteration=20),
              "variants": ("both",), "taus": (0.5,), "progress": False}
    local = evaluate(traces, n_jobs=1, **kwargs)
    with cluster(scheduler):
        remote = evaluate(traces, **kwargs)
    assert json.dumps(_clean(local.to_dict())) == json.dumps(_clean(remote.to_dict()))
