"""The calibrated presets reproduce the behaviour statistics they were fitted to, out of sample.

Fitting used cohort seeds 101-104 (`bench/calibrate.py`); seed 8 is used nowhere else. Targets
are the paper's (`humans.CALIBRATION_TARGETS`); nothing about L2 or methods is checked here.
"""

from __future__ import annotations

import pytest

from app.domains import get_domain
from app.learning.humans import CALIBRATION_TARGETS
from app.learning.simulate import human_stats, simulate_cohort

HELD_OUT_SEED = 8
TOLERANCE = 0.05
# What the presets do NOT reproduce within ±0.05 on this seed (docs/learning_sim.md, "Presets"):
# the measured value is pinned as a regression, not counted as a success. Sandwich cannot match
# rejection rate and timestep inconsistency together even in sample; block sorting stays above
# the paper's timestep inconsistency and, here, its rejection rate.
KNOWN_MISSES: dict[tuple[str, str], float] = {
    ("sandwich", "robot_rejection_rate"): 0.19979265730228501,  # target 0.30
    ("block_sorting", "timestep_inconsistency"): 0.4972552387413068,  # target 0.41
    ("block_sorting", "robot_rejection_rate"): 0.3694234558011648,  # target 0.30
}


def _flat(stats: dict) -> dict[str, float]:
    return {
        "timestep_inconsistency": stats["timestep_inconsistency"]["mean"],
        "label_inconsistency": stats["label_inconsistency"]["mean"],
        "implicit_timestep_inconsistency": stats["implicit"]["timestep_inconsistency"]["mean"],
        "implicit_label_inconsistency": stats["implicit"]["label_inconsistency"]["mean"],
        "robot_rejection_rate": stats["robot_rejection_rate"]["mean"],
    }


@pytest.mark.parametrize("name", ["sandwich", "block_sorting"])
def test_presets_reproduce_their_targets_on_a_held_out_seed(name: str) -> None:
    domain = get_domain(name)
    cohort = simulate_cohort(domain, 6, 2, seed=HELD_OUT_SEED)  # mixed condition, presets
    measured = _flat(human_stats(domain, cohort))
    for key, target in CALIBRATION_TARGETS[name].items():
        if (name, key) in KNOWN_MISSES:
            assert measured[key] == pytest.approx(KNOWN_MISSES[name, key], abs=1e-6)
            assert abs(measured[key] - target) > TOLERANCE  # still a miss: update docs if not
        else:
            assert abs(measured[key] - target) <= TOLERANCE, (key, measured[key], target)
