"""Benchmark: the full LOPO offline evaluation of a simulated 18-participant Study A cohort.

Both tasks, half the participants recorded under Fixed-Rule and half under Human-Implication,
every non-LLM method (GP methods over the 25 (σ_l², σ_b²) settings, KNN over k ∈ {3,5,7,9}),
run with joblib over all cores, then with n_jobs=1 in the same process for the ratio.

    .venv/bin/python bench/evaluate.py [--participants 18] [--full] [--skip-serial]

`--full` adds the explicit-only / implicit-only variants (Tables 2-3) and τ ∈ {0.25, 0.75}.

With `--db`, times ``implied evaluate --study study_a`` (full horizon, the CLI's defaults) on
each Study A database built through the flow by `bench/study_db.py`, in its own process: wall
time and peak RSS of the process tree (joblib workers included), N per task from the report.

    .venv/bin/python bench/evaluate.py --db var/bench/study_a-18.sqlite var/bench/study_a.sqlite
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.domains import get_domain  # noqa: E402
from app.evaluation.run import DEFAULT_METHODS, evaluate  # noqa: E402
from app.evaluation.sources import from_cohort  # noqa: E402
from app.learning.learner import LearnerConfig  # noqa: E402
from app.learning.simulate import simulate_cohort  # noqa: E402

TASKS = ("sandwich", "block_sorting")


def cohort(participants: int, seed: int) -> list:
    """Study A: per task, the first half recorded under Fixed-Rule, the rest Human-Implication."""
    traces = []
    half = participants // 2
    for task in TASKS:
        dom = get_domain(task)
        for label, n, implication in (("f", half, "fixed"), ("h", participants - half, "human")):
            sim = simulate_cohort(dom, n, episodes=3, seed=seed + (label == "h"),
                                  config=LearnerConfig(), condition=implication)
            traces += [replace(t, participant=f"{label}{t.participant}") for t in from_cohort(sim)]
    return traces


def load() -> str:
    """The 1-minute load average: the machine is shared, so figures need it beside them."""
    return f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def timed(traces: list, n_jobs: int, full: bool, horizon: str) -> tuple[float, object]:
    """Wall time of one evaluation."""
    variants = ("both", "explicit", "implicit") if full else ("both",)
    taus = (0.25, 0.5, 0.75) if full else (0.5,)
    start = time.perf_counter()
    result = evaluate(traces, DEFAULT_METHODS, variants=variants, taus=taus, n_jobs=n_jobs,
                      progress=False, horizon=horizon)
    return time.perf_counter() - start, result


def from_databases(paths: list[Path], n_jobs: int, horizon: str) -> None:
    """``implied evaluate --study`` on each database: seconds, peak RSS, participants."""
    import json
    import tempfile

    from bench.rss import measure

    root = Path(__file__).resolve().parent.parent
    for db in paths:
        with tempfile.TemporaryDirectory() as out:
            wall, peak, code, cpu = measure(
                [sys.executable, "-m", "app.cli", "evaluate", "--study", "study_a", "--url",
                 f"sqlite:///{db}", "--out", out, "--n-jobs", str(n_jobs), "--quiet",
                 "--horizon", horizon], cwd=root)
            report = json.loads((Path(out) / "report.json").read_text()) if code == 0 else {}
        cohort = report.get("cohort", {})
        print(f"implied evaluate --study ({db.name}, horizon {horizon}, n_jobs {n_jobs}): "
              f"{wall:.1f} s wall, {cpu:.1f} s CPU, peak RSS {peak:.0f} MB, "
              f"N per task {cohort.get('participants')}, "
              f"left out {len(cohort.get('left_out', []))}, eval steps "
              f"{report.get('eval_steps')} (exit {code}; {load()})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--db", type=Path, nargs="+", help="Study A databases (bench/study_db.py)")
    parser.add_argument("--participants", type=int, default=18)
    parser.add_argument("--n-jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--full", action="store_true")
    parser.add_argument("--skip-serial", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--horizon", choices=("full", "eval"), default="eval",
                        help="eval (default): replay to the evaluation step, where tables are read")
    args = parser.parse_args()
    if args.db:
        horizon = args.horizon if "--horizon" in sys.argv else "full"  # the issue: full
        from_databases(args.db, args.n_jobs, horizon)
        return

    start = time.perf_counter()
    traces = cohort(args.participants, args.seed)
    steps = sum(t.n_steps for t in traces)
    print(f"simulated {len(traces)} traces ({args.participants} participants x {len(TASKS)} "
          f"tasks, {steps} steps) in {time.perf_counter() - start:.1f} s")
    parallel, result = timed(traces, args.n_jobs, args.full, args.horizon)
    print(f"evaluation n_jobs={args.n_jobs} horizon={args.horizon}: {parallel:.1f} s "
          f"({len(result.selections)} LOPO choices, {len(result.curves)} replays; "
          f"target < 120 s; {load()})")
    for task, table in result.tables["both"].items():
        cells = ", ".join(f"{m} L2 {r['l2']['mean']:.2f} F1 {r['f1']['mean']:.2f}"
                          for m, r in table["rows"].items())
        print(f"  {task} @ step {table['step'] + 1}: {cells}")
    if not args.skip_serial:
        serial, _ = timed(traces, 1, args.full, args.horizon)
        print(f"evaluation n_jobs=1: {serial:.1f} s ({load()}); "
              f"speed-up x{serial / parallel:.2f}")


if __name__ == "__main__":
    main()
