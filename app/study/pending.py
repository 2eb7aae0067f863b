"""The step between an action and its feedback: both chosen actions and the state they lead to.

The action submission decides it (the robot's draw included) and the feedback submission records
it as a Step; in between it is stored on the session row as JSON (`StudySession.pending`), and the
feedback page, the step's pictures and clip (app.study.images) and the dashboard read it here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class PendingStep:
    """Step `t` of episode `episode_id` (block step `n`), chosen and not yet judged."""

    episode_id: int
    t: int
    n: int
    human_action: str
    human_feasible: list[str]
    robot_action: str
    robot_feasible: list[str]
    robot_probs: list[float]
    robot_blocked: bool
    estimate: list[float]
    state_after: dict[str, Any]
    client_time_action: str | None
    server_time_action: str
    lab_correction: dict[str, Any] | None = None  # lab mode: what really happened (app.lab)

    def to_json(self) -> dict[str, Any]:
        """The JSON stored on the session row (no lab correction key outside lab mode)."""
        data = {f.name: getattr(self, f.name) for f in fields(self)}  # (asdict deep-copies)
        if data["lab_correction"] is None:
            del data["lab_correction"]
        return data

    def changed(self, **changes: Any) -> PendingStep:
        """The same step with `changes` (the lab's undo and correction of a step)."""
        return replace(self, **changes)

    @property
    def step(self) -> tuple[int, int]:
        """(episode id, t): the step's key (a robot command's, a button press's)."""
        return self.episode_id, self.t

    def unchosen(self, agent: str) -> list[str]:
        """The keys `agent` could have chosen but did not."""
        chosen = getattr(self, f"{agent}_action")
        return [k for k in getattr(self, f"{agent}_feasible") if k != chosen]

    def moves(self) -> dict[str, Any]:
        """Both actions, the robot's giving way and the state after (what a picture marks)."""
        return {"robot_action": self.robot_action, "human_action": self.human_action,
                "robot_blocked": self.robot_blocked, "state_after": self.state_after}

    def is_step(self, episode_id: int, t: int) -> bool:
        """Whether this is step `t` of episode `episode_id`."""
        return episode_id == self.episode_id and t == self.t


def pending_of(sess: Any) -> PendingStep | None:
    """The session's pending step, if it has one."""
    return PendingStep(**sess.pending) if sess.pending else None
