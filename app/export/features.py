"""``features``: the names of the feature vectors' entries, per domain (issue 21 item 8).

Every weight vector in the export (``episodes.true_weights``, ``steps.belief_estimate``, the
belief snapshots' estimate, mean and samples) lists one weight per feature of its domain, in the
domain's feature order; this table names them, so an analyst reads the vectors without the code.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import models as m
from app.domains import get_domain
from app.export.columns import Col

FEATURES = [
    Col("domain", "task domain", "episodes.domain"),
    Col("domain_version", "domain VERSION the episodes were recorded with",
        "episodes.domain_version"),
    Col("index", "position of the feature in every weight vector of the domain (from 0)",
        kind="int"),
    Col("feature", "the feature's name", kind="str"),
]


def features_rows(db: Session, ids: list[int]) -> Iterator[dict[str, Any]]:
    """One row per feature of every domain (and version) the sessions `ids` played."""
    used = db.execute(select(m.Episode.domain, m.Episode.domain_version)
                      .where(m.Episode.session_id.in_(ids)).distinct()
                      .order_by(m.Episode.domain, m.Episode.domain_version)).all()
    for domain, version in used:
        for i, name in enumerate(get_domain(domain).feature_names):
            yield {"domain": domain, "domain_version": version, "index": i, "feature": name}
