"""A lab's own calibration targets from recorded sessions (`implied evaluate --targets-out`).

The simulated participant of a domain without paper targets is fitted to the lab's pilot by
`bench/calibrate.py --targets FILE` (issue 25). The file holds, per domain, the same behaviour
statistics the paper's presets were fitted to, computed as `simulate.participant_stats` does
(per participant, then the mean): timestep and label inconsistency against the fixed rule
(sec. 3) overall and for the implicit modality (the human's own sets), and the robot rejection
rate (share of button presses that rejected the robot's action).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.evaluation.traces import Trace, by_task
from app.learning import metrics

__all__ = ["FORMAT", "pilot_targets", "trace_statistics", "write_targets"]

FORMAT = "implied-calibration-targets/1"


def trace_statistics(trace: Trace) -> dict[str, float]:
    """One participant's statistics on one task (nan where it gave no such labels)."""
    history = list(trace.history)
    implicit = [o for o in history if o.collaborator == "human"]
    presses = [o.direct for o in history if o.collaborator == "robot" and o.direct is not None]
    return {
        "timestep_inconsistency": metrics.timestep_inconsistency(history),
        "label_inconsistency": metrics.label_inconsistency(history),
        "implicit_timestep_inconsistency": metrics.timestep_inconsistency(implicit),
        "implicit_label_inconsistency": metrics.label_inconsistency(implicit),
        "robot_rejection_rate": (float(np.mean([not p for p in presses])) if presses
                                 else math.nan),
    }


def pilot_targets(traces: Sequence[Trace]) -> dict[str, Any]:
    """Per task: each statistic's mean over participants (a statistic no one has is left out),
    with the participant count behind it."""
    domains, counts = {}, {}
    for task, ts in by_task(list(traces)).items():
        rows = [trace_statistics(t) for t in ts]
        means = {}
        for key in rows[0]:
            values = [r[key] for r in rows if not math.isnan(r[key])]
            if values:
                means[key] = round(float(np.mean(values)), 4)
        domains[task] = means
        counts[task] = len(rows)
    return {"format": FORMAT, "domains": domains, "participants": counts}


def write_targets(traces: Sequence[Trace], path: Path) -> Path:
    """`pilot_targets` as JSON at `path` (what `bench/calibrate.py --targets` reads)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(pilot_targets(traces), indent=1) + "\n")
    return path
