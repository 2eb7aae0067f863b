"""The dashboard's "Session length" card (issue 23): the estimate from the study file beside what
completed sessions took (app.study.duration, app.study.page_times)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from app.db import models as m
from app.study import duration, page_times


def session_length(db: Session, version: m.StudyVersion | None) -> dict[str, Any] | None:
    """{"estimate", "warnings", "stated", "measured", "kinds"} for the study's latest version."""
    if version is None:
        return None
    # deferred: loads scipy
    from app.study.sessions import study_config

    cfg = study_config(version)
    est, warnings = duration.for_dashboard(cfg, version.content_hash)
    measured = page_times.measured(db, version.study_id)
    kinds = sorted(set(est.parts) | set((measured or {}).get("kinds", {})),
                   key=lambda k: -est.parts.get(k, 0.0))
    return {"estimate": est, "warnings": warnings, "measured": measured, "kinds": kinds,
            "stated": duration.consent_minutes(cfg.consent_text)}
