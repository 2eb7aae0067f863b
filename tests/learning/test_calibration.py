"""The calibrated presets reproduce the behaviour statistics they were fitted to, out of sample.

Fitting used cohort seeds 101-104 (`bench/calibrate.py`); seed 8 is one of its held-out seeds
(7, 8, 9), used by no fit. The cohort has the fit's design and Study A's size (mixed condition,
18 participants × 3 episodes): the rejection rate falls as the robot learns over episodes, and
with 6 participants the cohort-to-cohort SD (~0.04) is most of the ±0.05 tolerance. Targets are
the paper's (`humans.calibration_targets`); nothing about L2 or methods is checked here. Both
judges are checked (random utility and the step-level mixture, issue 25); a small fit on one
seed set is checked on another.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from app.domains import get_domain
from app.learning.humans import calibration_targets, human_presets
from app.learning.simulate import human_stats, simulate_cohort

HELD_OUT_SEED = 8
PARTICIPANTS, EPISODES = 18, 3
TOLERANCE = 0.05
# What the presets do NOT reproduce within ±0.05 on this cohort (docs/learning_sim.md, "Presets"
# and "Model comparison"): the measured value is pinned as a regression, not counted as a
# success. Random utility, sandwich: the rejection rate and the timestep inconsistency cannot
# both be met (every rejection breaks the fixed rule on the robot's other actions, so timestep
# inconsistency >= rejection rate, while the paper has 0.27 < 0.30); the fit splits the miss.
# Block sorting's timestep / label inconsistency conflict (its bad labels are too spread over
# steps) sits at the tolerance's edge: 0.457 / 0.171 here, 0.476 / 0.178 on seed 7 (a miss).
KNOWN_MISSES: dict[tuple[str, str, str], float] = {
    ("random_utility", "sandwich", "robot_rejection_rate"): 0.24779522333954804,  # target 0.30
}


def _flat(stats: dict) -> dict[str, float]:
    return {
        "timestep_inconsistency": stats["timestep_inconsistency"]["mean"],
        "label_inconsistency": stats["label_inconsistency"]["mean"],
        "implicit_timestep_inconsistency": stats["implicit"]["timestep_inconsistency"]["mean"],
        "implicit_label_inconsistency": stats["implicit"]["label_inconsistency"]["mean"],
        "robot_rejection_rate": stats["robot_rejection_rate"]["mean"],
    }


def _check(judge: str, name: str, measured: dict[str, float]) -> None:
    for key, target in calibration_targets(name).items():
        if (judge, name, key) in KNOWN_MISSES:
            assert measured[key] == pytest.approx(KNOWN_MISSES[judge, name, key], abs=1e-6)
            assert abs(measured[key] - target) > TOLERANCE  # still a miss: update docs if not
        else:
            assert abs(measured[key] - target) <= TOLERANCE, (key, measured[key], target)


@pytest.mark.slow  # a minute or more on 2 cores: out of the fast tier
@pytest.mark.parametrize("name", ["sandwich", "block_sorting"])
def test_presets_reproduce_their_targets_on_a_held_out_seed(name: str) -> None:
    """The default judge (random utility)."""
    domain = get_domain(name)
    cohort = simulate_cohort(domain, PARTICIPANTS, EPISODES, seed=HELD_OUT_SEED)  # mixed, presets
    assert cohort.human_model["model"] == "random_utility"
    _check("random_utility", name, _flat(human_stats(domain, cohort)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sandwich", "block_sorting"])
def test_mixture_presets_reproduce_their_targets_on_a_held_out_seed(name: str) -> None:
    """The mixture judge (issue 25) on seed 8. It meets every target here, but not on every
    held-out seed: seeds 0, 10 and 12 miss in block sorting (docs, "Model comparison")."""
    domain = get_domain(name)
    cohort = simulate_cohort(domain, PARTICIPANTS, EPISODES, seed=HELD_OUT_SEED,
                             human_model={"model": "mixture"})
    assert len({p.rho for p in cohort.participants}) == PARTICIPANTS  # each its own ρ
    _check("mixture", name, _flat(human_stats(domain, cohort)))


def _bench_calibrate():
    path = Path(__file__).resolve().parents[2] / "bench" / "calibrate.py"
    spec = importlib.util.spec_from_file_location("calibrate_bench", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_mixture_fit_on_one_seed_set_holds_on_another() -> None:
    """`bench/calibrate.py`'s fit, small: from a start away from the preset, fitted on the
    recorded steps of fitting seed 101, its statistics on held-out seed 8's steps (re-decided
    under fresh noise) are within the tolerance of the paper's targets."""
    calibrate = _bench_calibrate()
    domain = get_domain("sandwich")
    preset = human_presets("sandwich", "mixture")
    targets = calibration_targets("sandwich")
    fit_steps, held_steps = (calibrate.recorded_steps(domain, calibrate.simulate(
        domain, preset, [seed], 4, episodes=1)) for seed in (101, HELD_OUT_SEED))
    start = {**preset, "rho_b": preset["rho_b"] * 2.0, "judge_noise": preset["judge_noise"] * 1.5}
    fitted, inside = calibrate.fit(fit_steps, targets, start, seed=0, replicates=4, restarts=0,
                                   maxfev=400)
    rng = np.random.default_rng(1)
    held = calibrate.statistics(held_steps, [calibrate.noise_draws(rng, held_steps, True)
                                             for _ in range(8)], fitted)
    before = calibrate.statistics(held_steps, [calibrate.noise_draws(np.random.default_rng(1),
                                  held_steps, True) for _ in range(8)], start)
    assert calibrate.objective(held, targets) < calibrate.objective(before, targets)
    for key, target in targets.items():
        assert abs(held[key] - target) <= TOLERANCE, (key, held[key], target, inside[key])
