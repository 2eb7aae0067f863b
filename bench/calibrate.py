"""Fit the random-utility human's per-domain presets to the paper's behaviour statistics only.

Targets (`humans.CALIBRATION_TARGETS`): timestep / label inconsistency of the participants'
labels against the fixed rule (overall; sandwich also implicit-only) and a robot rejection rate
of 0.30. Never L2, never a method comparison (issue 14).

Method, per domain and round: simulate Study A cohorts (mixed condition, 6 participants × 3
episodes) on the fitting seeds with the current parameters and keep every visited state with the
robot's executed action; then minimise the squared distance of the statistics to the targets by
Nelder–Mead over the parameters, re-deciding every recorded step with `humans.decide` under
common random numbers (`REPLICATES` fixed noise draws per step), plus a weak pull (1e-3) of the
log-parameters towards the start, which only matters where the targets leave a direction free.
The next round re-simulates with the fit (the states a human visits depend on how it acts).
At the end the fitted presets are checked by a full simulation on a held-out seed.

    .venv/bin/python bench/calibrate.py [--domains sandwich,block_sorting] [--seeds 101,102,103,104]
        [--holdout 7] [--rounds 2] [--participants 6]

Prints fitted vs target and the preset rows to paste into `humans.HUMAN_PRESETS`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.domains import get_domain  # noqa: E402
from app.learning.evidence import match_key  # noqa: E402
from app.learning.humans import (  # noqa: E402
    CALIBRATION_TARGETS,
    HUMAN_PRESETS,
    decide,
    draw_noise,
)
from app.learning.simulate import (  # noqa: E402
    human_stats,
    simulate_cohort,
)

FITTED = ("beta", "judge_noise", "own_margin", "perception_noise", "button_margin", "alt_margin")
REPLICATES = 8
PRIOR_WEIGHT = 1e-3


def recorded_steps(domain: Any, cohorts: list[Any]) -> dict[str, np.ndarray]:
    """Padded rewards of both agents' options at every recorded step, robot index, participant."""
    from app.learning.humans import make_human

    rows_h, rows_r, robot, who = [], [], [], []
    for c, cohort in enumerate(cohorts):
        for p in cohort.participants:
            human = make_human(domain, p.option, np.random.default_rng(0), cohort.human_model)
            for e in p.episodes:
                for s in e.steps:
                    state = domain.state_from_dict(s.state)
                    keys_r, r_r = human.rewards(state, "robot")
                    _, r_h = human.rewards(state, "human")
                    rows_h.append(r_h)
                    rows_r.append(r_r)
                    robot.append(match_key(tuple(keys_r), s.robot))
                    who.append(c * 1000 + p.participant)
    width_h = max(len(r) for r in rows_h)
    width_r = max(len(r) for r in rows_r)

    def pad(rows: list[np.ndarray], width: int) -> np.ndarray:
        out = np.full((len(rows), width), -np.inf)
        for i, r in enumerate(rows):
            out[i, :len(r)] = r
        return out

    return {"r_h": pad(rows_h, width_h), "r_r": pad(rows_r, width_r),
            "robot": np.array(robot), "who": np.unique(who, return_inverse=True)[1]}


def statistics(steps: dict[str, np.ndarray], noise: list[dict], params: dict) -> dict[str, float]:
    """The targets' statistics of the recorded steps re-decided with `params` (per participant,
    then averaged, as `simulate.human_stats` does), pooled over the noise replicates."""
    r_h, r_r, robot, who = steps["r_h"], steps["r_r"], steps["robot"], steps["who"]
    n = len(robot)
    sums: dict[str, list[np.ndarray]] = {}
    alt_r = np.isfinite(r_r) & (np.arange(r_r.shape[1]) != robot[:, None])
    for draws in noise:
        out = decide(r_h, r_r, robot, draws, params)
        alt_h = np.isfinite(r_h) & (np.arange(r_h.shape[1]) != out["chosen"][:, None])
        bad_h = out["own"] & alt_h  # the fixed rule rejects every unchosen own action
        bad_r = (out["robot_labels"] == out["button"][:, None]) & alt_r  # fixed: not button
        n_h, n_r = alt_h.sum(1), alt_r.sum(1)
        per_step = {
            "labels": n_h + n_r, "bad": bad_h.sum(1) + bad_r.sum(1),
            "labels_h": n_h, "bad_h": bad_h.sum(1),
            "step": (n_h + n_r) > 0, "step_bad": (bad_h.sum(1) + bad_r.sum(1)) > 0,
            "step_h": n_h > 0, "step_bad_h": bad_h.sum(1) > 0,
            "press": np.ones(n), "reject": ~out["button"],
        }
        for key, v in per_step.items():
            sums.setdefault(key, []).append(np.bincount(who, v.astype(float)))
    total = {k: np.sum(v, axis=0) for k, v in sums.items()}

    def rate(num: str, den: str) -> float:
        keep = total[den] > 0
        return float(np.mean(total[num][keep] / total[den][keep])) if keep.any() else np.nan

    return {
        "timestep_inconsistency": rate("step_bad", "step"),
        "label_inconsistency": rate("bad", "labels"),
        "implicit_timestep_inconsistency": rate("step_bad_h", "step_h"),
        "implicit_label_inconsistency": rate("bad_h", "labels_h"),
        "robot_rejection_rate": rate("reject", "press"),
    }


def fit(steps: dict[str, np.ndarray], targets: dict[str, float], start: dict,
        seed: int) -> tuple[dict[str, float], dict[str, float]]:
    """Nelder–Mead on log-parameters, common random numbers, weak pull towards `start`.

    Returns the fitted parameters and their statistics on the recorded steps (in-sample)."""
    rng = np.random.default_rng(seed)
    noise = [draw_noise(rng, steps["r_h"].shape, steps["r_r"].shape) for _ in range(REPLICATES)]
    x0 = np.log([max(start[k], 1e-3) for k in FITTED])

    def params_of(x: np.ndarray) -> dict[str, float]:
        return {**start, **dict(zip(FITTED, np.exp(x).tolist(), strict=True))}

    def loss(x: np.ndarray) -> float:
        stats = statistics(steps, noise, params_of(x))
        miss = sum((stats[k] - v) ** 2 for k, v in targets.items())
        return float(miss + PRIOR_WEIGHT * np.sum((x - x0) ** 2))

    best = minimize(loss, x0, method="Nelder-Mead",
                    options={"maxfev": 1500, "xatol": 1e-3, "fatol": 1e-7})
    fitted = {k: round(v, 3) for k, v in params_of(best.x).items()}
    return fitted, statistics(steps, noise, fitted)


def simulate(domain: Any, params: dict, seeds: list[int], participants: int) -> list[Any]:
    """Study A cohorts (mixed condition) of the fitting seeds with these parameters."""
    model = {"model": "random_utility", **params}
    return [simulate_cohort(domain, participants, 3, seed=s, human_model=model) for s in seeds]


def main(argv: list[str] | None = None) -> int:
    """Fit every domain, print fitted vs target, check on the held-out seed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", default="sandwich,block_sorting")
    parser.add_argument("--seeds", default="101,102,103,104")
    parser.add_argument("--holdout", type=int, default=7)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--participants", type=int, default=6)
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    presets = {}
    for name in args.domains.split(","):
        domain = get_domain(name)
        targets = CALIBRATION_TARGETS[name]
        params = dict(HUMAN_PRESETS[name])
        for r in range(args.rounds):
            t0 = time.perf_counter()
            steps = recorded_steps(domain, simulate(domain, params, seeds, args.participants))
            params, inside = fit(steps, targets, params, seed=r)
            shown = ", ".join(f"{k} {v:.3f}" for k, v in inside.items() if k in targets)
            print(f"{name} round {r + 1}: {len(steps['robot'])} steps, "
                  f"{time.perf_counter() - t0:.0f} s, fitted {params}; on these steps: {shown}",
                  flush=True)
        presets[name] = params
        holdout = simulate_cohort(domain, args.participants * 2, 3, seed=args.holdout,
                                  human_model={"model": "random_utility", **params})
        stats = human_stats(domain, holdout)
        flat = {
            "timestep_inconsistency": stats["timestep_inconsistency"],
            "label_inconsistency": stats["label_inconsistency"],
            "implicit_timestep_inconsistency": stats["implicit"]["timestep_inconsistency"],
            "implicit_label_inconsistency": stats["implicit"]["label_inconsistency"],
            "robot_rejection_rate": stats["robot_rejection_rate"],
        }
        print(f"\n{name}: held-out seed {args.holdout}, {args.participants * 2} participants "
              "x 3 episodes, full simulation")
        print(f"{'statistic':<34}{'target':>8}{'fitted (mean ± SE)':>22}")
        for key, stat in flat.items():
            target = targets.get(key)
            shown = "—" if target is None else f"{target:.2f}"
            print(f"{key:<34}{shown:>8}{stat['mean']:>14.3f} ± {stat['se']:.3f}")
        print()
    print("HUMAN_PRESETS = {")
    for name, params in presets.items():
        print(f"    {name!r}: {params},")
    print("}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
