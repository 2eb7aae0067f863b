"""A simulated-human preset records the behaviour it was calibrated on; a changed domain warns."""

from __future__ import annotations

import pytest

import app.domains.fingerprint as fingerprints
import app.evaluation.power as power
import app.learning.simulate as simulate
from app.cli import main
from app.domains import get_plugin
from app.domains.paper import PAPER_DOMAINS
from app.learning.humans import preset_warning

CALIBRATED = "the simulated participant was calibrated on another version of domain"


@pytest.mark.parametrize("name", PAPER_DOMAINS)
def test_the_papers_presets_were_calibrated_on_todays_behaviour(name: str) -> None:
    plugin = get_plugin(name)
    if plugin.humans is None:
        pytest.skip(f"{name} has no preset")
    assert plugin.humans.calibrated_on == fingerprints.fingerprint(plugin)["behaviour"]
    assert preset_warning(name) is None


@pytest.fixture
def changed(monkeypatch):
    real = fingerprints.fingerprint
    monkeypatch.setattr(fingerprints, "fingerprint",
                        lambda plugin: {**real(plugin), "behaviour": "0123456789abcdef"})

    def stop(*args, **kwargs):
        raise ValueError("stopped by the test")

    monkeypatch.setattr(simulate, "simulate_cohort", stop)  # the warning comes before the work
    monkeypatch.setattr(power, "Design", stop)


def test_a_changed_domain_warns_unless_the_preset_is_unused(changed) -> None:
    line = preset_warning("block_sorting")
    assert line is not None and CALIBRATED in line and "0123456789abcdef" in line
    assert preset_warning("block_sorting", {"model": "boltzmann"}) is None
    every = dict.fromkeys(("beta", "judge_noise", "own_margin", "perception_noise",
                           "button_margin", "alt_margin", "lapse"), 0.1)
    assert preset_warning("block_sorting", {"model": "random_utility", **every}) is None


@pytest.mark.parametrize("command", [
    ["simulate", "--domain", "block_sorting", "--participants", "2", "--episodes", "1"],
    ["power", "--domain", "block_sorting", "--sizes", "2", "--episodes", "1"],
])
def test_simulate_and_power_warn_on_stderr(changed, capsys, command, tmp_path) -> None:
    out = ["--out", str(tmp_path / "out")]
    assert main([*command, *out]) == 2  # stopped by the test after the warning
    err = capsys.readouterr().err
    assert f"implied {command[0]}: warning: {CALIBRATED} 'block_sorting'" in err
    assert main([*command, *out, "--human-model", "boltzmann"]) == 2
    assert CALIBRATED not in capsys.readouterr().err
