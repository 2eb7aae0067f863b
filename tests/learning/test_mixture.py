"""The step-level mixture judge (issue 25): fixed-rule labels with probability ρ, else judged."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.domains import get_domain
from app.learning.humans import MixtureHuman, decide, draw_noise, draw_rho
from app.learning.simulate import Cohort, simulate_cohort

SANDWICH = get_domain("sandwich")
JUDGE = {"beta": 2.0, "judge_noise": 0.3, "own_margin": 0.4, "perception_noise": 1.5,
         "button_margin": 0.1, "alt_margin": 0.05, "lapse": 0.0}


def _steps(n: int = 400, a_h: int = 4, a_r: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    r_h, r_r = rng.normal(size=(n, a_h)), rng.normal(size=(n, a_r))
    r_h[::7, -1] = -np.inf  # padded rows, as the calibration's
    robot = rng.integers(0, a_r - 1, size=n)
    noise = draw_noise(rng, r_h.shape, r_r.shape, mixture=True)
    return r_h, r_r, robot, noise


def test_rule_following_steps_label_as_the_fixed_rule_from_the_press() -> None:
    r_h, r_r, robot, noise = _steps()
    out = decide(r_h, r_r, robot, noise, {**JUDGE, "rho": 1.0})
    assert not out["own"].any()  # implicit: every unchosen own action rejected
    alt = np.isfinite(r_r)
    expected = np.where(alt, ~out["button"][:, None], False)
    others = np.arange(r_r.shape[1]) != robot[:, None]
    assert np.array_equal(out["robot_labels"] & others, expected & others)  # explicit: ≠ press


def test_deliberating_steps_are_the_random_utility_judgement() -> None:
    r_h, r_r, robot, noise = _steps()
    plain = {k: v for k, v in noise.items() if k != "follow"}
    ru = decide(r_h, r_r, robot, plain, JUDGE)
    mixed = decide(r_h, r_r, robot, noise, {**JUDGE, "rho": 0.0})
    for key in ("own", "robot_labels", "button", "chosen"):
        assert np.array_equal(ru[key], mixed[key])
    half = decide(r_h, r_r, robot, noise, {**JUDGE, "rho": 0.5})
    follow = noise["follow"] < 0.5
    assert np.array_equal(half["button"], ru["button"])  # the press is the same judgement
    assert np.array_equal(half["own"][~follow], ru["own"][~follow])
    assert 0.4 < follow.mean() < 0.6


def test_rho_is_drawn_from_the_participants_generator_and_recorded() -> None:
    a, b = 2.0, 5.0
    one = MixtureHuman(SANDWICH, "A", np.random.default_rng(4), rho_a=a, rho_b=b, **JUDGE)
    again = MixtureHuman(SANDWICH, "A", np.random.default_rng(4), rho_a=a, rho_b=b, **JUDGE)
    assert one.rho == again.rho == pytest.approx(float(draw_rho(
        np.random.default_rng(4).random(), a, b)))
    assert one.params()["rho"] == one.rho
    draws = draw_rho(np.random.default_rng(0).random(20000), a, b)
    assert draws.mean() == pytest.approx(a / (a + b), abs=0.01)  # Beta(a, b) by inverse CDF
    with pytest.raises(ValueError, match="must be > 0"):
        MixtureHuman(SANDWICH, "A", np.random.default_rng(0), rho_a=0.0, **JUDGE)


def test_a_mixture_cohort_records_each_participants_rho_and_round_trips() -> None:
    model = {"model": "mixture", **JUDGE, "rho_a": 1.0, "rho_b": 1.0}
    cohort = simulate_cohort(SANDWICH, 2, 1, seed=3, human_model=model, max_steps=6)
    rhos = [p.rho for p in cohort.participants]
    assert all(0.0 <= r <= 1.0 for r in rhos) and rhos[0] != rhos[1]
    assert Cohort.from_dict(json.loads(json.dumps(cohort.to_dict()))) == cohort
    plain = simulate_cohort(SANDWICH, 1, 1, seed=3, max_steps=6,
                            human_model={"model": "random_utility"})
    assert plain.participants[0].rho is None  # random utility: no ρ, its stream unchanged
