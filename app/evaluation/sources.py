"""Where traces come from: a study in the database, an export directory, a simulated cohort."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from app.evaluation.traces import Trace


def from_cohort(cohort: Any) -> list[Trace]:
    """Traces of a simulated cohort (`app.learning.simulate.Cohort`), one per participant."""
    from app.domains import get_domain
    from app.learning.simulate import episode_history, episode_seed

    dom = get_domain(cohort.domain)
    traces = []
    for p in cohort.participants:
        history, steps, n = [], [], 0
        for ep in p.episodes:
            options = episode_history(dom, ep)
            for i, o in enumerate(options):
                history.append(o)
                steps.append(n + i // 2)  # two feedback sets (robot, human) per step
            n += len(ep.steps)
        traces.append(Trace(
            participant=f"p{p.participant}", task=cohort.domain,
            w_true=np.asarray(p.w_true, float), history=tuple(history), steps=tuple(steps),
            seed=episode_seed(cohort.seed, p.participant, 0),
            condition=str(cohort.config.get("implication", "")),
        ))
    return traces


def from_export(directory: Path, include_excluded: bool = False) -> list[Trace]:
    """Traces of an export directory written by `implied export`."""
    from app.export.reader import read_export, traces_from_tables

    return traces_from_tables(read_export(directory), include_excluded=include_excluded)


def from_database(db: Any, study_id: str, include_excluded: bool = False) -> list[Trace]:
    """Traces of a study straight from the database (the same tables an export writes)."""
    from app.export import tables
    from app.export.reader import traces_from_tables

    data = tables.build(db, study_id, exclude_excluded=not include_excluded)
    return traces_from_tables(data, include_excluded=include_excluded)
