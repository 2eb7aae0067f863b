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


def _power(design: power.Design) -> list[dict]:
    return power.summarise(design, [job() for job in power.jobs(design)])["power"]


def test_same_method_twice_is_significant_about_alpha_of_the_time() -> None:
    """Two arms learning online under the same rule differ only by chance: power = α."""
    design = power.Design("block_sorting", (3,), ("fixed", "fixed"), "l2", "between", 2, 40, 0,
                          human_model=MODEL, config=FAST, max_steps=2)
    (row,) = _power(design)
    assert row["estimable"] == 40 and row["models"] == ["lme"]
    assert row["ci"][0] <= 0.05 <= row["ci"][1]
    assert row["power"] <= 0.25


def test_power_does_not_fall_with_n_within_its_ci() -> None:
    """The oracle's labels vs the fixed rule on accuracy (an effect that exists), N 2 vs 6."""
    design = power.Design("block_sorting", (2, 6), ("fixed", "human"), "accuracy", "within", 1,
                          8, 0, human_model=MODEL, config=FAST, max_steps=4)
    small, large = _power(design)
    assert large["power"] >= small["ci"][0] and small["power"] <= large["ci"][1]
    assert large["power"] >= small["power"]
    assert large["mean_contrast"] > 0  # human labels agree with themselves better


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
