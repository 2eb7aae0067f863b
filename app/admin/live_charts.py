"""The session page's charts, computed once per learner update (issue 21).

A block's charts show its finished learner updates only, so they change exactly when one more
update is done: the block's *version* (done updates and the last one's id) names that state. A
chart is drawn once per (session, block, chart, version) in each server process and kept in a
small LRU; the key comes from the database, so no process ever serves an older state than the
database holds, and the page's image URLs carry the version, so a browser keeps a chart until the
next update. The F1 curve grows by one point per block step (a past point never changes: it
relabels only the history up to its step with a seed of its own), so each process computes the
new points only.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.admin import charts, monitor
from app.db import models as m
from app.domains import get_domain
from app.learning.learner import LearnerConfig
from app.study.beliefs import history

CHARTS = ("belief", "l2", "f1")  # one each; "all" is the three in a row (the live page's)
_DONE = m.LearnerUpdate.status == "done"


class LRU:
    """A thread-safe, size-bounded mapping (least recently used entry dropped first)."""

    def __init__(self, size: int) -> None:
        self.size, self._items, self._lock = size, OrderedDict(), threading.Lock()

    def get(self, key: Any) -> Any:
        with self._lock:
            if key not in self._items:
                return None
            self._items.move_to_end(key)
            return self._items[key]

    def put(self, key: Any, value: Any) -> None:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


SVGS = LRU(512)  # (session, block, chart, version) -> SVG bytes
F1_POINTS = LRU(128)  # (session, block, learner config) -> {model: [F1 after block step 0..n]}


def block_versions(db: Session, session_id: int) -> dict[int, str]:
    """{block: version} of every started block: ``<done updates>.<last done update id>``."""
    versions = {block: "0.0" for block in db.scalars(
        select(m.Episode.block_index).where(m.Episode.session_id == session_id).distinct())}
    for block, count, last in db.execute(
            select(m.LearnerUpdate.block_index, func.count(), func.max(m.LearnerUpdate.id))
            .where(m.LearnerUpdate.session_id == session_id, _DONE)
            .group_by(m.LearnerUpdate.block_index)):
        versions[block] = f"{count}.{last}"
    return dict(sorted(versions.items()))


def chart_svg(db: Session, session_id: int, block: int, chart: str) -> tuple[bytes, str] | None:
    """(SVG, version) of one chart of a block as of its last finished update; None when the
    block or the chart does not exist."""
    version = block_versions(db, session_id).get(block)
    if version is None or chart not in (*CHARTS, "all"):
        return None
    return cached(db, session_id, block, chart, version), version


def cached(db: Session, session_id: int, block: int, chart: str, version: str,
           series: dict[str, Any] | None = None) -> bytes:
    """The chart as of `version`, drawn unless this process drew it before ("all": the three,
    from one read of the block's beliefs)."""
    key = (session_id, block, chart, version)
    svg = SVGS.get(key)
    if svg is None:
        if chart == "all":
            series = monitor.belief_series(db, session_id).get(block)
            svg = charts.row([cached(db, session_id, block, c, version, series) for c in CHARTS])
        else:
            svg = draw(db, session_id, block, chart, series)
        SVGS.put(key, svg)
    return svg


def draw(db: Session, session_id: int, block: int, chart: str,
         series: dict[str, Any] | None = None) -> bytes:
    """Compute and draw one chart from the database (what the cache saves); `series` is the
    block's `monitor.belief_series` when the caller has it."""
    series = series or monitor.belief_series(db, session_id).get(block) or {
        "domain": "", "condition": "", "w_true": None, "n": [], "estimates": []}
    title = f"{series['domain']} · {series['condition']}"
    if chart == "belief":
        names = tuple(get_domain(series["domain"]).feature_names) if series["domain"] else ()
        return charts.belief_chart(series["n"], series["estimates"], names, series["w_true"],
                                   f"belief ŵ · {title}")
    if chart == "l2":
        l2 = monitor.l2_series(series)
        return charts.line_chart({"L2": (series["n"], l2)} if l2 else {},
                                 f"L2 error to the chosen preference · {title}", "L2")
    f1 = f1_curves(db, session_id, block, series["n"][-1] if series["n"] else None)
    return charts.line_chart({k: (list(range(len(v))), v) for k, v in f1.items()},
                             f"F1 vs participant labels · {title}", "F1", (0.0, 1.05))


def f1_curves(db: Session, session_id: int, block: int, upto_n: int | None) -> dict[str, list]:
    """F1 per implication model up to the block's last updated step: the history read so far
    and the points computed so far are kept (neither changes), so only new steps are read and
    only new points computed."""
    if upto_n is None:
        return {}
    config = learner_config(db, session_id, block)
    key = (session_id, block, json.dumps(config.to_dict(), sort_keys=True, default=str))
    seen = F1_POINTS.get(key)
    if seen is None or seen["n"] > upto_n:
        seen = {"n": -1, "options": [], "curves": {}}
    if upto_n > seen["n"]:
        new, _ = history(db, session_id, block, upto_n=upto_n, after_n=seen["n"])
        options = seen["options"] + new
        seen = {"n": upto_n, "options": options,
                "curves": monitor.f1_points(options, config, session_id, seen["curves"])}
        F1_POINTS.put(key, seen)
    return seen["curves"]


def learner_config(db: Session, session_id: int, block: int):
    """The learner config of the block's last update (the defaults before the first)."""
    row = db.scalars(select(m.LearnerUpdate.config).where(
        m.LearnerUpdate.session_id == session_id, m.LearnerUpdate.block_index == block)
        .order_by(m.LearnerUpdate.id.desc()).limit(1)).first()
    return LearnerConfig.from_dict(row) if row else LearnerConfig()
