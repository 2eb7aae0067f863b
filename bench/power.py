"""Benchmark: `implied power` wall time per cohort and per participant, joblib vs a Dask cluster.

Runs one power grid twice in this process, with joblib (`--n-jobs`, the baseline) and on a
`distributed.LocalCluster` with as many worker processes, checks both give the same result, and
prints wall time, time per cohort and per simulated participant, the Dask / joblib ratio and the
extrapolation to the issue's grid (sizes 6/12/18, 100 cohorts each, 3 episodes; per-cohort cost
taken as proportional to its participant count).

    .venv/bin/python bench/power.py [--domain sandwich] [--sizes 6] [--cohorts 2]
        [--episodes 3] [--design within] [--methods fixed,implied] [--n-jobs 2]

Not part of the test suite.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.evaluation import power  # noqa: E402
from app.evaluation.parallel import cluster, run_jobs  # noqa: E402
from app.learning.simulate import complete_human_model  # noqa: E402

FULL_SIZES, FULL_COHORTS = (6, 12, 18), 100


def timed(design: power.Design, n_jobs: int, address: str | None) -> tuple[float, list]:
    """Wall time and trials of one run of the grid."""
    start = time.perf_counter()
    with cluster(address):
        trials = run_jobs(power.jobs(design), n_jobs, "cohorts", progress=False)
    return time.perf_counter() - start, trials


def main(argv: list[str] | None = None) -> int:
    """Time the grid with joblib and on a LocalCluster; print figures and the ratio."""
    from distributed import LocalCluster

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", default="sandwich")
    parser.add_argument("--sizes", default="6")
    parser.add_argument("--cohorts", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--design", default="within")
    parser.add_argument("--methods", default="fixed,implied")
    parser.add_argument("--n-jobs", type=int, default=2)
    args = parser.parse_args(argv)
    sizes = tuple(int(s) for s in args.sizes.split(","))
    design = power.Design(args.domain, sizes, tuple(args.methods.split(",")), "l2", args.design,
                          args.episodes, args.cohorts, 0,
                          human_model=complete_human_model(args.domain, None))
    arms = 2 if args.design == "between" else 1
    people = sum(sizes) * args.cohorts * arms
    local, trials = timed(design, args.n_jobs, None)
    with LocalCluster(n_workers=args.n_jobs, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as lc:
        remote, dask_trials = timed(design, args.n_jobs, lc.scheduler_address)
    assert trials == dask_trials, "Dask and joblib gave different trials"
    print(f"{args.domain}, {args.design} {args.methods}, sizes {sizes}, {args.cohorts} cohorts "
          f"each, {args.episodes} episodes: {len(trials)} cohorts, {people} simulated "
          f"participants, {args.n_jobs} jobs")
    for name, wall in (("joblib (baseline)", local), ("dask LocalCluster", remote)):
        print(f"{name:<20} wall {wall:7.1f} s  per cohort {wall / len(trials):6.1f} s  "
              f"per participant {wall / people:5.2f} s")
    print(f"dask / joblib wall-time ratio: {remote / local:.2f}")
    full_people = sum(FULL_SIZES) * FULL_COHORTS * arms
    per_person = local / people
    print(f"extrapolated to sizes {FULL_SIZES} x {FULL_COHORTS} cohorts ({full_people} "
          f"participants): {full_people * per_person / 3600:.1f} h with {args.n_jobs} jobs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
