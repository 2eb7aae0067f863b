"""Fit a simulated judge's per-domain presets to the paper's behaviour statistics only.

Targets (each domain plugin's `humans.calibration_targets`, or a lab's own pilot statistics with
`--targets FILE`, as `implied evaluate --targets-out` writes them): timestep / label inconsistency
of the participants' labels against the fixed rule (overall; sandwich also implicit-only) and a
robot rejection rate of 0.30. Never L2, never a method comparison (issue 14).

`--human-model random_utility` (default) fits the random-utility judge's seven parameters;
`mixture` (issue 25) fits them jointly with the Beta(rho_a, rho_b) of each participant's
rule-following probability ρ: every participant of the recorded steps draws its ρ by inverse CDF
of a fixed uniform per noise replicate (`humans.draw_rho`), so the loss stays a function of a, b
under common random numbers.

Method, per domain and round: simulate Study A cohorts (mixed condition, 6 participants × 3
episodes) on the fitting seeds with the current parameters and keep every visited state with the
robot's executed action; then minimise the largest miss plus the sum of squared misses of the
statistics (`objective`) by Nelder–Mead over the parameters (log scale; lapse on a logit scale),
from the current parameters and `--restarts` random starts around them, re-deciding every
recorded step with `humans.decide` under common random numbers (`--replicates` fixed noise draws
per step), plus a weak pull (1e-3) of the coordinates towards the start, which only matters where
the targets leave a direction free. The next round re-simulates with the fit (the states a human
visits depend on how it acts). At the end the fitted presets are checked by full simulations on
held-out seeds (per seed, mean and SD); each round also prints how often a rejection already
breaks the fixed rule on the robot's other actions, and the parameters at a bound.

    nice -n 5 .venv/bin/python bench/calibrate.py [--domains sandwich,block_sorting]
        [--seeds 101,102,103,104] [--holdout 7,8,9] [--holdout-participants 18]
        [--holdout-episodes 3] [--rounds 3] [--participants 6] [--replicates 16] [--restarts 2]
        [--human-model random_utility|mixture] [--targets FILE] [--no-fit]

Prints fitted vs target and the preset rows to paste into the domain's `HUMANS` preset.
"""

from __future__ import annotations

import argparse
import json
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
    PARAMS,
    calibration_targets,
    decide,
    draw_noise,
    draw_rho,
    human_presets,
    uncalibrated_defaults,
)
from app.learning.simulate import (  # noqa: E402
    human_stats,
    simulate_cohort,
)

FITTED = PARAMS["random_utility"]
STATISTICS = ("timestep_inconsistency", "label_inconsistency", "implicit_timestep_inconsistency",
              "implicit_label_inconsistency", "robot_rejection_rate")
MIXTURE_START = {"rho_a": 1.0, "rho_b": 3.0}  # ρ's Beta when no mixture preset exists: mean 1/4
REPLICATES = 16
PRIOR_WEIGHT = 1e-3
LAPSE_MAX = 0.5  # lapse = LAPSE_MAX * sigmoid(x): a coin flip on every label at most half the time
LAPSE_START = 0.005  # a lapse of exactly 0 has no logit; the fit moves it where it helps
SPREAD = 1.5  # random restarts move each coordinate by up to ×/÷ e**SPREAD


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
        out = decided(steps, draws, params)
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


def decided(steps: dict[str, np.ndarray], draws: dict, params: dict) -> dict[str, np.ndarray]:
    """`humans.decide` on the recorded steps; a mixture draw also gives each participant its ρ
    from its uniform (``rho_u``) and the current Beta."""
    if "follow" in draws:
        rho = draw_rho(draws["rho_u"], params["rho_a"], params["rho_b"])[steps["who"]]
        params = {**params, "rho": rho}
    return decide(steps["r_h"], steps["r_r"], steps["robot"], draws, params)


def noise_draws(rng: np.random.Generator, steps: dict[str, np.ndarray], mixture: bool) -> dict:
    """One replicate of standard draws for every recorded step (and ρ uniforms per participant)."""
    draws = draw_noise(rng, steps["r_h"].shape, steps["r_r"].shape, mixture)
    if mixture:
        draws["rho_u"] = rng.random(int(steps["who"].max()) + 1)
    return draws


def fit(steps: dict[str, np.ndarray], targets: dict[str, float], start: dict, seed: int,
        replicates: int = REPLICATES, restarts: int = 2,
        maxfev: int = 1500) -> tuple[dict[str, float], dict[str, float]]:
    """Nelder–Mead on log-parameters under common random numbers, from `start` and `restarts`
    random starts near it (the loss is piecewise constant in the parameters, so one simplex can
    stall), with a weak pull towards `start`.

    Returns the fitted parameters and their statistics on the recorded steps (in-sample)."""
    rng = np.random.default_rng(seed)
    names = fitted_names(start)
    noise = [noise_draws(rng, steps, "rho_a" in start) for _ in range(replicates)]
    x0 = to_x(start, names)

    def loss(x: np.ndarray) -> float:
        stats = statistics(steps, noise, {**start, **of_x(x, names)})
        return objective(stats, targets) + PRIOR_WEIGHT * float(np.sum((x - x0) ** 2))

    best = min((minimize(loss, x, method="Nelder-Mead",
                         options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-7})
                for x in [x0, *starts_around(x0, restarts, rng)]), key=lambda r: r.fun)
    fitted = {**start, **{k: round(v, 3) for k, v in of_x(best.x, names).items()}}
    print("  " + structure(steps, noise, fitted), flush=True)
    return fitted, statistics(steps, noise, fitted)


def structure(steps: dict[str, np.ndarray], noise: list[dict], params: dict) -> str:
    """Why rejection and timestep inconsistency are tied: on a step the button rejects, how often
    the robot-side labels already break the fixed rule (it accepts every alternative)."""
    r_r, robot = steps["r_r"], steps["robot"]
    alt_r = np.isfinite(r_r) & (np.arange(r_r.shape[1]) != robot[:, None])
    rejected = broken = 0
    for draws in noise:
        out = decided(steps, draws, params)
        reject = ~out["button"]
        bad = ((out["robot_labels"] == out["button"][:, None]) & alt_r).any(1)
        rejected += int(reject.sum())
        broken += int((bad & reject).sum())
    low = [k for k in fitted_names(params) if params[k] < 0.01]
    return (f"P(robot labels break the fixed rule | reject) = {broken / max(rejected, 1):.3f}; "
            f"parameters at their lower bound (< 0.01): {', '.join(low) or 'none'}"
            + ("; lapse at its upper bound" if params["lapse"] > 0.99 * LAPSE_MAX else ""))


def objective(stats: dict[str, float], targets: dict[str, float]) -> float:
    """Largest miss plus the sum of squared misses: a Chebyshev fit (what the held-out check
    asks, every statistic within a tolerance) with least squares breaking its ties."""
    miss = np.array([stats[k] - v for k, v in targets.items()])
    return float(np.abs(miss).max() + np.sum(miss ** 2))


def fitted_names(params: dict) -> tuple[str, ...]:
    """The parameters a fit moves: the random-utility seven, plus ρ's Beta for the mixture."""
    return PARAMS["mixture" if "rho_a" in params else "random_utility"]


def to_x(params: dict[str, float], names: tuple[str, ...] = FITTED) -> np.ndarray:
    """Unconstrained coordinates: log of every parameter, logit of lapse / LAPSE_MAX."""
    lapse = min(max(params.get("lapse", 0.0), LAPSE_START), LAPSE_MAX * 0.99) / LAPSE_MAX
    return np.array([np.log(lapse / (1.0 - lapse)) if k == "lapse" else
                     np.log(max(params[k], 1e-3)) for k in names])


def of_x(x: np.ndarray, names: tuple[str, ...] = FITTED) -> dict[str, float]:
    """Inverse of `to_x`."""
    return {k: float(LAPSE_MAX / (1.0 + np.exp(-v))) if k == "lapse" else float(np.exp(v))
            for k, v in zip(names, x, strict=True)}


def starts_around(x0: np.ndarray, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """`n` further Nelder–Mead starts, each coordinate moved by up to ×/÷ e**SPREAD from `x0`."""
    return [x0 + rng.uniform(-SPREAD, SPREAD, size=len(x0)) for _ in range(n)]


def simulate(domain: Any, params: dict, seeds: list[int], participants: int,
             episodes: int = 3) -> list[Any]:
    """Study A cohorts (mixed condition) of `seeds` with these parameters."""
    model = {"model": "mixture" if "rho_a" in params else "random_utility", **params}
    return [simulate_cohort(domain, participants, episodes, seed=s, human_model=model)
            for s in seeds]


def flat_stats(domain: Any, cohort: Any) -> dict[str, dict]:
    """`human_stats` with the implicit pair under the target names."""
    stats = human_stats(domain, cohort)
    return {
        "timestep_inconsistency": stats["timestep_inconsistency"],
        "label_inconsistency": stats["label_inconsistency"],
        "implicit_timestep_inconsistency": stats["implicit"]["timestep_inconsistency"],
        "implicit_label_inconsistency": stats["implicit"]["label_inconsistency"],
        "robot_rejection_rate": stats["robot_rejection_rate"],
    }


def held_out(domain: Any, params: dict, targets: dict[str, float], seeds: list[int],
             participants: int, episodes: int) -> list[dict[str, dict]]:
    """Full simulations on seeds no fit used: per-seed cohort means, their mean and SD, the
    mean within-cohort SE over participants (the paper reports its own: ±0.01-0.03), the worst
    per-seed miss and the miss of the mean."""
    rows = [flat_stats(domain, c) for c in simulate(domain, params, seeds, participants,
                                                    episodes)]
    print(f"\n{domain.NAME}: held-out seeds {','.join(map(str, seeds))}, {participants} "
          f"participants x {episodes} episodes each, full simulation")
    print(f"{'statistic':<34}{'target':>8}{'per seed':>{8 * len(seeds)}}{'mean':>8}"
          f"{'SD':>7}{'SE in':>7}{'worst miss':>12}{'mean miss':>11}")
    for key in rows[0]:
        values = np.array([r[key]["mean"] for r in rows], dtype=float)
        within = np.nanmean([np.nan if r[key]["se"] is None else r[key]["se"] for r in rows])
        target = targets.get(key)
        worst = "—" if target is None else f"{np.max(np.abs(values - target)):.3f}"
        bias = "—" if target is None else f"{abs(values.mean() - target):.3f}"
        sd = f"{values.std(ddof=1):.3f}" if len(values) > 1 else "—"
        print(f"{key:<34}{'—' if target is None else f'{target:.2f}':>8}"
              + "".join(f"{v:8.3f}" for v in values)
              + f"{values.mean():8.3f}{sd:>7}{within:7.3f}{worst:>12}{bias:>11}")
    return rows


def load_targets(path: Path, domains: list[str]) -> dict[str, dict[str, float]]:
    """A lab's targets file (`implied evaluate --targets-out`): per domain, statistic -> value.

    ValueError saying what is wrong: not JSON, a domain missing, an unknown statistic, a value
    outside [0, 1]."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"targets file {path}: {exc}") from None
    per_domain = data.get("domains") if isinstance(data, dict) else None
    if not isinstance(per_domain, dict):
        raise ValueError(f"targets file {path}: expected {{\"domains\": {{domain: {{statistic: "
                         "value}}}}}} (implied evaluate --targets-out)")
    out = {}
    for name in domains:
        given = per_domain.get(name)
        if not isinstance(given, dict) or not given:
            raise ValueError(f"targets file {path} has no targets for domain {name!r} "
                             f"(it has: {', '.join(per_domain) or 'none'})")
        unknown = set(given) - set(STATISTICS)
        if unknown:
            raise ValueError(f"targets file {path}, {name}: unknown statistic(s) "
                             f"{sorted(unknown)}; valid: {', '.join(STATISTICS)}")
        bad = [k for k, v in given.items()
               if not isinstance(v, int | float) or not 0.0 <= float(v) <= 1.0]
        if bad:
            raise ValueError(f"targets file {path}, {name}: {bad} must be numbers in [0, 1]")
        out[name] = {k: float(v) for k, v in given.items()}
    return out


def start_params(name: str, kind: str) -> dict[str, float]:
    """Where a fit starts: the domain's preset of `kind`; a mixture without one starts from the
    random-utility preset and ρ ~ Beta(1, 3); a domain without presets from the defaults."""
    try:
        return human_presets(name, kind)
    except ValueError:
        pass
    try:
        base = human_presets(name, "random_utility")
    except ValueError:
        return uncalibrated_defaults(kind)
    return {**base, **MIXTURE_START} if kind == "mixture" else base


def main(argv: list[str] | None = None) -> int:
    """Fit every domain, print fitted vs target, check on held-out seeds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", default="sandwich,block_sorting")
    parser.add_argument("--seeds", default="101,102,103,104")
    parser.add_argument("--holdout", default="7,8,9",
                        help="held-out cohort seeds (comma-separated)")
    parser.add_argument("--holdout-participants", type=int, default=18)
    parser.add_argument("--holdout-episodes", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--participants", type=int, default=6)
    parser.add_argument("--replicates", type=int, default=REPLICATES)
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--human-model", choices=tuple(PARAMS), default="random_utility",
                        help="the judge to fit (mixture: also ρ's Beta)")
    parser.add_argument("--targets", type=Path,
                        help="a lab's own targets (implied evaluate --targets-out) instead of "
                             "the domain's paper targets")
    parser.add_argument("--no-fit", action="store_true",
                        help="only the held-out check of the current presets")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    holdout = [int(s) for s in args.holdout.split(",") if s]
    if set(seeds) & set(holdout):
        parser.error("a held-out seed is also a fitting seed")
    names = args.domains.split(",")
    try:
        own = load_targets(args.targets, names) if args.targets else None
    except ValueError as exc:
        parser.error(str(exc))
    presets = {}
    for name in names:
        domain = get_domain(name)
        targets = own[name] if own else calibration_targets(name)
        if not targets:
            parser.error(f"domain {name!r} has no calibration targets; pass --targets FILE "
                         "(implied evaluate --targets-out on a pilot study writes one)")
        params = start_params(name, args.human_model)
        for r in range(0 if args.no_fit else args.rounds):
            t0 = time.perf_counter()
            steps = recorded_steps(domain, simulate(domain, params, seeds, args.participants))
            before = statistics(steps, [noise_draws(np.random.default_rng(99), steps,
                                                    args.human_model == "mixture")], params)
            params, inside = fit(steps, targets, params, seed=r, replicates=args.replicates,
                                 restarts=args.restarts)
            shown = ", ".join(f"{k} {before[k]:.3f}->{v:.3f}" for k, v in inside.items()
                              if k in targets)
            print(f"{name} round {r + 1}: {len(steps['robot'])} steps, "
                  f"{time.perf_counter() - t0:.0f} s, fitted {params}; on these steps "
                  f"(start -> fit): {shown}", flush=True)
        presets[name] = params
        if holdout:
            held_out(domain, params, targets, holdout, args.holdout_participants,
                     args.holdout_episodes)
        print(flush=True)
    print(f"{args.human_model} presets (each domain's HUMANS) = {{")
    for name, params in presets.items():
        print(f"    {name!r}: {params},")
    print("}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
