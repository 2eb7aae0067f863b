"""Small builders of feedback sets for learner tests."""

from __future__ import annotations

import numpy as np

from app.learning.evidence import Options


def make_options(
    r_goal,
    phi,
    chosen: int,
    direct: bool | None,
    collaborator: str = "robot",
    t: int = 0,
    human_labels: dict[str, bool] | None = None,
) -> Options:
    """An `Options` with keys a0, a1, ... over the given arrays."""
    r_goal = np.asarray(r_goal, float)
    keys = tuple(f"a{i}" for i in range(len(r_goal)))
    return Options(
        t=t,
        collaborator=collaborator,
        modality="explicit" if collaborator == "robot" else "implicit",
        keys=keys,
        r_goal=r_goal,
        phi=np.asarray(phi, float),
        chosen=chosen,
        direct=direct,
        human_labels=human_labels,
    )


def random_history(rng: np.random.Generator, steps: int, n: int = 6, d: int = 4) -> list[Options]:
    """`steps` joint steps of random robot (explicit) and human (implicit) feedback sets."""
    history = []
    for t in range(steps):
        for who in ("robot", "human"):
            direct = bool(rng.random() < 0.6) if who == "robot" else True
            history.append(
                make_options(
                    rng.normal(size=n), rng.normal(size=(n, d)), int(rng.integers(n)), direct,
                    who, t,
                )
            )
    return history
