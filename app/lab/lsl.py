"""Lab Streaming Layer markers (extra ``[lsl]``, pylsl): each step event as a string marker.

With ``[lab] lsl_markers = true`` the server opens one irregular-rate string stream per study
(type ``Markers``, name and source id ``implied-<study>``) and pushes a JSON marker at each
event: ``human_action`` (operator entry / perception), ``command_sent``, ``accepted``, ``done``,
``failed``, ``press``, ``step_closed``, ``pause``, ``stop``, ``resume``. Each marker carries
the session, the step and the server's UTC time, so video, audio and eye tracking recorded with
LSL (LabRecorder) line up with the study's log; LSL's own time stamp is the push time.
"""

from __future__ import annotations

import json
import logging
import threading
from typing import Any

from app.db.base import utcnow

log = logging.getLogger(__name__)


class Markers:
    """The per-study marker outlets of one app (made on first use)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._outlets: dict[str, Any] = {}
        self._warned = False

    def push(self, study_id: str, event: str, **data: Any) -> bool:
        """Push one marker; False when pylsl is not installed (warned once)."""
        outlet = self._outlet(study_id)
        if outlet is None:
            return False
        outlet.push_sample([json.dumps({"event": event, "study": study_id,
                                        "server_time": utcnow().isoformat(), **data},
                                       separators=(",", ":"), default=str)])
        return True

    def _outlet(self, study_id: str) -> Any:
        with self._lock:
            if study_id in self._outlets:
                return self._outlets[study_id]
            try:
                # optional dependency
                import pylsl
            except ImportError:
                if not self._warned:
                    log.warning("[lab] lsl_markers = true but pylsl is not installed: "
                                "pip install 'implied-study[lsl]'")
                    self._warned = True
                return None
            name = f"implied-{study_id}"
            info = pylsl.StreamInfo(name, "Markers", 1, pylsl.IRREGULAR_RATE, "string", name)
            outlet = self._outlets[study_id] = pylsl.StreamOutlet(info)
            return outlet


def mark(app: Any, study_id: str, event: str, **data: Any) -> None:
    """Push `event` if the study asks for LSL markers (a no-op otherwise)."""
    config = getattr(app.state, "studies", {}).get(study_id)
    if config is None or config.lab is None or not config.lab.lsl_markers:
        return
    markers = getattr(app.state, "lab_markers", None)
    if markers is None:
        markers = app.state.lab_markers = Markers()
    markers.push(study_id, event, **data)
