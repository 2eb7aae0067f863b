"""Experiment: does the simulated cohort order Human ≤ IMPLIED < Fixed-Rule on L2 (Table 1)?

Simulates Study-A-sized cohorts (18 participants × 3 episodes by default; the robot learning online
from the participants' labels), replays each with Human, IMPLIED and Fixed-Rule under each PIE
stopping criterion, and prints L2 and F1 at the earliest completion step, the IMPLIED / Fixed-Rule
L2 ratio (baseline: Fixed-Rule, same run) and two diagnostics of IMPLIED's GP at the end of each
history: the share of the human's feedback sets it labels all-accepted (such a set carries no
information: `pie.pack` drops it) and its acceptance rate of unchosen actions next to the
participant's.

    .venv/bin/python bench/implication_gap.py [--participants 18] [--seeds 0,1,2,3,4,5,6,7]
        [--criteria step] [--domains sandwich,block_sorting] [--human-beta 0.5]

Not part of the test suite: it is the measurement behind issue 4's note and docs/learning_sim.md.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.domains import get_domain  # noqa: E402
from app.learning.implication import get_implication  # noqa: E402
from app.learning.learner import LearnerConfig  # noqa: E402
from app.learning.replay import replay  # noqa: E402
from app.learning.simulate import participant_history, simulate_cohort  # noqa: E402

METHODS = ("human", "implied", "fixed")


def gp_diagnostics(domain: Any, cohort: Any, config: LearnerConfig) -> tuple[float, ...]:
    """(all-accepted human sets under IMPLIED, under the labels; IMPLIED and label accept rates)."""
    implied = get_implication("implied")
    full_implied, full_human, acc_implied, acc_human = [], [], [], []
    for p in cohort.participants:
        history = participant_history(domain, p)
        labels, _ = implied(history, config, np.random.default_rng(0))
        for o, lab in zip(history, labels, strict=True):
            given = o.human_labels or {}
            if o.direct is None or not lab:
                continue
            acc_implied += list(lab.values())
            acc_human += [given[k] for k in lab if k in given]
            if o.collaborator == "human":
                full_implied.append(all(lab.values()))
                full_human.append(all(given.get(k, False) for k in lab))
    return tuple(float(np.mean(x)) for x in (full_implied, full_human, acc_implied, acc_human))


def run_one(domain_name: str, participants: int, seed: int, criterion: str,
            human_beta: float | None = None) -> dict:
    """One cohort, one criterion: L2 and F1 per method plus the GP diagnostics."""
    domain = get_domain(domain_name)
    config = replace(LearnerConfig(), criterion=criterion)
    human = {} if human_beta is None else {"beta": human_beta}
    cohort = simulate_cohort(domain, participants, 3, seed, config=config, human_model=human,
                             condition="human")
    result = replay(cohort, METHODS, config=config, seed=seed, n_jobs=2)["methods"]
    row = {m: (result[m]["l2"]["mean"], result[m]["f1"]["mean"]) for m in METHODS}
    return {"methods": row, "diag": gp_diagnostics(domain, cohort, config)}


def main(argv: list[str] | None = None) -> int:
    """Print one line per (domain, criterion, seed) and a holds-count per (domain, criterion)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=18)
    parser.add_argument("--seeds", default="0,1,2,3,4,5,6,7")
    parser.add_argument("--criteria", default="step", help="comma-separated: step,loglik,grad")
    parser.add_argument("--human-beta", type=float, default=None,
                        help="the simulated human's β (default: the domain's preset)")
    parser.add_argument("--domains", default="sandwich,block_sorting")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    print("domain         criterion seed  L2 Human IMPLIED  Fixed  I/F   F1 I    F   "
          "all-acc I / labels  accept I / labels  H<=I<F")
    for domain_name in args.domains.split(","):
        for criterion in args.criteria.split(","):
            holds = 0
            for seed in seeds:
                out = run_one(domain_name, args.participants, seed, criterion, args.human_beta)
                (lh, _), (li, fi), (lf, ff) = (out["methods"][m] for m in METHODS)
                ok = lh <= li < lf
                holds += ok
                d = out["diag"]
                print(f"{domain_name:14s} {criterion:9s} {seed:4d}  {lh:8.2f} {li:7.2f} {lf:6.2f} "
                      f"{li / lf:5.2f}  {fi:4.2f} {ff:4.2f}  {d[0]:9.2f} / {d[1]:4.2f}  "
                      f"{d[2]:8.2f} / {d[3]:4.2f}  {'yes' if ok else 'no'}", flush=True)
            print(f"{domain_name} {criterion}: Human <= IMPLIED < Fixed held for "
                  f"{holds}/{len(seeds)} seeds", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
