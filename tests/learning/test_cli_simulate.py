"""``implied simulate``: table, JSON schema, byte-identical reruns, exit code 2 on bad arguments."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main

ARGS = ["simulate", "--domain", "block_sorting", "--participants", "2", "--episodes", "1",
        "--seed", "3", "--methods", "human,fixed"]


def test_writes_the_schema_and_reruns_byte_identically(tmp_path: Path, capsys) -> None:
    first, second = tmp_path / "a.json", tmp_path / "sub" / "b.json"
    assert main([*ARGS, "--out", str(first)]) == 0
    printed = capsys.readouterr().out
    assert main([*ARGS, "--out", str(second)]) == 0
    assert first.read_bytes() == second.read_bytes()
    data = json.loads(first.read_text())
    assert set(data) == {"domain", "participants", "eval_step", "methods",
                         "seed", "episodes", "human_model", "learner",  # + what produced it
                         "domain_fingerprint", "judge",
                         "human_stats", "conditions"}
    assert data["human_model"]["model"] == data["judge"]["model"] == "random_utility"
    assert data["judge"]["calibrated"] == {"block_sorting": True}
    assert data["judge"]["preset_version"]["block_sorting"]  # which fit produced it
    assert data["learner"]["implication"] == "mixed"
    assert data["domain_fingerprint"]["distribution"] == "implied-study"  # what produced it
    assert data["conditions"] == {"fixed": 1, "human": 1}
    stats = data["human_stats"]
    assert set(stats) == {"timestep_inconsistency", "label_inconsistency", "implicit",
                          "explicit", "robot_rejection_rate"}
    for part in ("implicit", "explicit"):
        assert set(stats[part]) == {"timestep_inconsistency", "label_inconsistency"}
        assert set(stats[part]["label_inconsistency"]) == {"mean", "se"}
    assert 0.0 <= stats["robot_rejection_rate"]["mean"] <= 1.0
    assert "robot rejection rate" in printed and "online conditions" in printed
    assert data["domain"] == "block_sorting" and data["participants"] == 2
    assert list(data["methods"]) == ["human", "fixed"]
    for stats in data["methods"].values():
        f1s = ("f1", "f1_macro", "f1_weighted", "accuracy")
        assert set(stats) == {*f1s, "l2", "conflict", *(f"{f}_curve" for f in f1s)}
        for name in f1s:
            assert set(stats[name]) == {"mean", "se"}
            assert len(stats[f"{name}_curve"]) == data["eval_step"]
    assert "F1 weighted" in printed and "Accuracy" in printed
    # the printed table has a row per method with the written numbers
    human = data["methods"]["human"]["l2"]
    assert "Fixed-Rule" in printed and "timestep inconsistency" in printed
    row = printed.split("Human", 1)[1].splitlines()[0]
    assert f"{human['mean']:.2f} ± {human['se']:.2f}" in row


@pytest.mark.parametrize(
    "change, message",
    [
        (["--domain", "chess"], "unknown domain 'chess'; installed: block_sorting, pizza"),
        (["--methods", "human,oracle"], "unknown method(s) ['oracle']; valid: human"),
        (["--methods", "fixed,fixed"], "listed twice"),
        (["--participants", "0"], "must be >= 1"),
        (["--seed", "x"], "invalid int value"),
        (["--n-jobs", "0"], "expected a count >= 1 or -1"),
        (["--human-threshold", "high"], "expected a number or 'none'"),
        (["--gp-variance", "exact"], "invalid choice: 'exact'"),
        (["--gp-scope", "agent"], "invalid choice: 'agent'"),
        (["--condition", "both"], "invalid choice: 'both'"),
        (["--human-model", "greedy"], "invalid choice: 'greedy'"),
    ],
)
def test_bad_arguments_exit_2(change: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*ARGS, *change])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "change, message",
    [
        (["--human-tolerance", "1"], "unknown random_utility human-model parameter(s) "
                                     "['tolerance']"),
        (["--human-model", "boltzmann", "--human-lapse", "0.1"], "['lapse']"),
        (["--dask-scheduler", "localhost:8786"], "must be tcp://HOST:PORT"),
        (["--human-model", "mixture", "--human-rho-a", "0"], "must be > 0"),
    ],
)
def test_parameters_of_the_other_model_exit_2(change: list[str], message: str, capsys) -> None:
    assert main([*ARGS, *change]) == 2
    assert message in capsys.readouterr().err


def test_a_domain_without_a_preset_runs_uncalibrated_and_says_so(tmp_path, capsys) -> None:
    from app.learning.humans import uncalibrated_defaults

    out = tmp_path / "pizza.json"
    assert main([*ARGS, "--domain", "pizza", "--max-steps", "3", "--out", str(out)]) == 0
    assert "the simulated participant is uncalibrated on domain 'pizza'" in (
        capsys.readouterr().err)
    data = json.loads(out.read_text())
    assert data["judge"] == {"model": "random_utility", "preset_version": {"pizza": ""},
                             "calibrated": {"pizza": False}}
    assert data["human_model"] == {"model": "random_utility",
                                   **uncalibrated_defaults("random_utility")}


def test_too_many_episodes_exit_2(capsys) -> None:
    assert main([*ARGS, "--episodes", "7"]) == 2
    assert "exceeds the 6 initial states" in capsys.readouterr().err


def test_llm_methods_need_an_endpoint(monkeypatch, capsys) -> None:
    monkeypatch.delenv("IMPLIED_LLM_BASE_URL", raising=False)
    assert main([*ARGS, "--methods", "llm"]) == 2
    assert "IMPLIED_LLM_BASE_URL" in capsys.readouterr().err


def test_gp_options_reach_the_replayed_config(monkeypatch, capsys) -> None:
    import app.learning.replay as replay_module

    seen = []
    original = replay_module.replay

    def spy(cohort, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        seen.append(cohort.config)
        return original(cohort, *args, **kwargs)

    monkeypatch.setattr(replay_module, "replay", spy)
    argv = [*ARGS, "--methods", "implied", "--gp-variance", "latent", "--gp-scope",
            "collaborator"]
    assert main(argv) == 0
    assert seen[0]["gp_variance"] == "latent" and seen[0]["gp_scope"] == "collaborator"
    assert "IMPLIED" in capsys.readouterr().out
