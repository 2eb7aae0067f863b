"""``implied power``: a null check (same method twice) and power growing with N, tiny grids."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main
from app.evaluation import power
from app.learning.learner import LearnerConfig
from app.learning.simulate import complete_human_model

FAST = LearnerConfig(max_iteration=20)  # few PIE iterations: the tests check the statistics
MODEL = complete_human_model("block_sorting", None)


def test_the_null_check_of_the_reports_model_holds_alpha() -> None:
    """Issue 21: both arms under the same rule differ only by chance, so the report's test
    (one task: OLS, metric ~ condition, at the earliest completion step) rejects at α and its
    SE matches the contrast's real spread. Grid fixed in advance: N = 8 per arm, one episode cut
    at 3 steps, 100 cohorts (measured: 5/100, SE/SD 1.00)."""
    design = power.Design("sandwich", (8,), ("fixed", "fixed"), "l2", "between", 1, 100, 0,
                          config=FAST, max_steps=3)
    result = power.summarise(design, [job() for job in power.jobs(design)])
    (row,) = result["power"]
    assert row["estimable"] == 100 and row["models"] == ["ols"]
    (check,) = result["calibration"]
    assert check["contains_alpha"] and check["ci"][0] <= 0.05 <= check["ci"][1]
    assert 0.8 <= row["se_over_sd"] <= 1.25  # the model's SE is the spread it claims
    assert abs(row["standardised"]) < 0.3  # no effect where there is none


def test_two_tasks_use_the_reports_mixed_model_one_row_per_task() -> None:
    """Every participant plays both tasks: metric ~ 0 + task + task:condition + (1 | p)."""
    design = power.Design("sandwich,block_sorting", (3,), ("fixed", "human"), "l2", "between", 1,
                          2, 0, config=FAST, max_steps=2, preferences="balanced")
    result = power.summarise(design, [job() for job in power.jobs(design)])
    assert [(r["task"], r["models"]) for r in result["power"]] == [
        ("sandwich", ["lme"]), ("block_sorting", ["lme"])]
    assert all(len(t["tests"]) == 2 and t["tests"][0]["step"] == 1 for t in result["trials"])
    assert "calibration" not in result and set(result["smallest_n"]) == {
        "sandwich", "block_sorting"}


def test_power_does_not_fall_with_n_within_its_ci() -> None:
    """The oracle's labels vs the fixed rule on accuracy (an effect that exists), N 2 vs 6."""
    design = power.Design("block_sorting", (2, 6), ("fixed", "human"), "accuracy", "within", 1,
                          8, 0, human_model=MODEL, config=FAST, max_steps=4)
    result = power.summarise(design, [job() for job in power.jobs(design)])
    small, large = result["power"]
    assert large["power"] >= small["ci"][0] and small["power"] <= large["ci"][1]
    assert large["power"] >= small["power"]
    assert large["mean_contrast"] > 0  # human labels agree with themselves better
    assert large["contrast_sd"] is not None and large["mean_se"] is not None
    reached = [r["size"] for r in result["power"] if r["power"] >= 0.8]
    assert result["smallest_n"] == {"block_sorting": reached[0] if reached else None}
    assert "smallest N reaching power 0.8 (block_sorting): " in power.table(result)


def test_designs_that_cannot_be_analysed_raise() -> None:
    with pytest.raises(ValueError, match="not available for a between design"):
        power.Design("sandwich", (4,), ("fixed", "implied"), "f1_weighted", "between")
    with pytest.raises(ValueError, match="within design needs two different methods"):
        power.Design("sandwich", (4,), ("fixed", "fixed"), "l2", "within")
    with pytest.raises(ValueError, match="cannot learn online"):
        power.Design("sandwich", (4,), ("fixed", "llm"), "l2", "between")


def test_cli_writes_table_json_and_svg(tmp_path: Path, capsys) -> None:
    argv = ["power", "--domain", "block_sorting", "--sizes", "2", "--episodes", "2", "--design",
            "between", "--methods", "fixed,human", "--cohorts", "2", "--max-steps", "2",
            "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "power" in out and "95 % CI" in out
    data = json.loads((tmp_path / "power.json").read_text())
    assert data["design"]["methods"] == ["fixed", "human"] and len(data["trials"]) == 2
    assert (tmp_path / "power.svg").read_text().lstrip().startswith("<?xml")
    assert main([*argv, "--calibrate"]) == 0  # the reference twice: a null check
    out = capsys.readouterr().out
    assert "fixed vs fixed" in out and "null check N = 2 block_sorting: rejection rate" in out
    assert main([*argv, "--design", "within", "--calibrate"]) == 2
    assert "--calibrate needs --design between" in capsys.readouterr().err


def test_cli_records_the_judge_and_runs_both(tmp_path: Path, capsys) -> None:
    from app.learning.humans import preset_version

    argv = ["power", "--domain", "block_sorting", "--sizes", "2", "--episodes", "1", "--design",
            "between", "--methods", "fixed,human", "--cohorts", "2", "--max-steps", "2",
            "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    one = json.loads((tmp_path / "power.json").read_text())
    assert one["judge"]["model"] == one["design"]["human_model"]["model"] == "random_utility"
    assert one["judge"]["preset_version"] == {
        "block_sorting": preset_version("block_sorting", "random_utility")} != {"block_sorting": ""}
    capsys.readouterr()
    assert main([*argv, "--human-model", "both"]) == 0
    out = capsys.readouterr().out
    assert "simulated participant: random_utility judge" in out
    assert "simulated participant: mixture judge" in out
    assert "how the plan depends on the simulated judge" in out
    both = json.loads((tmp_path / "power.json").read_text())
    assert set(both["judges"]) == set(both["smallest_n"]) == {"random_utility", "mixture"}
    for kind, result in both["judges"].items():
        assert result["judge"]["model"] == result["design"]["human_model"]["model"] == kind
        assert (tmp_path / f"power_{kind}.svg").is_file()
    assert both["judges"]["random_utility"]["trials"] == one["trials"]  # same seeds, same judge


def test_help_shows_every_default(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["power", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for default in ("(default: 100)", "(default: 0.05)", "(default: 0.8)", "(default: random)",
                    "(default: 150)", "(default: within)"):
        assert default in out, default


@pytest.mark.parametrize("change, message", [
    (["--sizes", "6,3"], "increasing integers >= 2"),
    (["--methods", "fixed"], "expected two methods"),
    (["--methods", "fixed,oracle"], "unknown method(s) ['oracle']"),
    (["--design", "crossover"], "invalid choice: 'crossover'"),
])
def test_bad_arguments_exit_2(change: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["power", "--domain", "sandwich", *change])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_design_exits_2(capsys) -> None:
    assert main(["power", "--domain", "sandwich", "--design", "between", "--metric",
                 "f1_weighted"]) == 2
    assert "not available for a between design" in capsys.readouterr().err
