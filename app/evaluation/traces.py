"""Recorded interactions as the evaluation sees them: one participant on one task."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from app.learning.evidence import Options


@dataclass(frozen=True)
class Trace:
    """All feedback sets of one participant on one task, in order (episodes concatenated).

    ``steps[i]`` is the task-level timestep (0-based, counted across the task's episodes) of
    ``history[i]``; a step contributes up to two Options (robot/explicit, human/implicit).
    """

    participant: str
    task: str
    w_true: np.ndarray
    history: tuple[Options, ...]
    steps: tuple[int, ...]
    seed: int = 0
    condition: str = ""
    live: dict = field(default_factory=dict)  # live metrics recorded by the server, if any
    goals: tuple[str, ...] = ()  # per episode, the LLM prompts' goal text (sandwich only)

    @property
    def n_steps(self) -> int:
        """Number of task-level timesteps recorded."""
        return max(self.steps) + 1 if self.steps else 0

    def upto(self, step: int) -> list[Options]:
        """The history of timesteps 0..step inclusive."""
        return [o for o, s in zip(self.history, self.steps, strict=True) if s <= step]


def only_modality(trace: Trace, modality: str) -> Trace:
    """The trace restricted to one modality (explicit-only / implicit-only variants, Tables 2-3)."""
    keep = [i for i, o in enumerate(trace.history) if o.modality == modality]
    return replace(
        trace,
        history=tuple(trace.history[i] for i in keep),
        steps=tuple(trace.steps[i] for i in keep),
    )


def earliest_completion_step(traces: list[Trace]) -> int:
    """Largest timestep every participant reached: min over traces of the last step (sec 5.1)."""
    return min(t.n_steps for t in traces) - 1


def by_task(traces: list[Trace]) -> dict[str, list[Trace]]:
    """Traces grouped by task name, participants in a stable order."""
    out: dict[str, list[Trace]] = {}
    for t in sorted(traces, key=lambda t: (t.task, t.participant)):
        out.setdefault(t.task, []).append(t)
    return out
