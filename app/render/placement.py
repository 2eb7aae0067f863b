"""Where a label goes on a picture: beside the things it names, clear of every label already
placed (issue 23: a label between scattered instances pointed at the wrong objects).

Pure geometry on pixel boxes (left, top, right, bottom); the overlay (app/render/overlay.py) says
what is labelled and draws. A label is tried at spots around each of its targets (below first,
the pictures' convention, then above, beside, on) and the free spot with the lowest cost wins:
covering other kinds' items costs most, being nearer another kind than its own too, then the
distance. A label that finds no free spot within `reach` of a target goes farther out and gets a
leader line to its nearest target.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

Box = tuple[float, float, float, float]  # left, top, right, bottom in pixels

GAP = 2.0  # pixels between a label and the thing it sits beside
FAR_RINGS = 6  # how many reaches out a label looks for room before it gives up
SIDES = 10  # spots `around` gives per target and gap
PROBE = 6  # free spots looked for one by one before all at once (most labels take an early one)
RANK_COST = 0.02  # a spot liked less by one rank costs this much more (a little over 0.5 px)
SPOTS_KEPT = 4096  # requests whose spots are kept (a few dozen per picture, ~5 kB each)


def overlaps(a: Box, b: Box) -> bool:
    """Whether boxes `a` and `b` share an area (touching edges do not)."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def shared_area(a: Box, b: Box) -> float:
    """The area `a` and `b` share, in square pixels."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def distance(a: Box, b: Box) -> float:
    """The shortest distance between boxes `a` and `b` in pixels (0 when they touch or overlap)."""
    dx = max(0.0, a[0] - b[2], b[0] - a[2])
    dy = max(0.0, a[1] - b[3], b[1] - a[3])
    return math.hypot(dx, dy)


def union(boxes: Sequence[Box]) -> Box:
    """The smallest box holding all of `boxes`."""
    return (min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes),
            max(b[3] for b in boxes))


def clusters(boxes: Sequence[Box], others: Sequence[Box] = ()) -> list[list[int]]:
    """Indices of `boxes` grouped into runs of neighbours: alike items side by side share a
    label, scattered ones get one each. Two are neighbours when their centres are less than
    three item sizes apart and no item of `others` sits between them."""
    def centre(b: Box) -> tuple[float, float]:
        return (b[0] + b[2]) / 2, (b[1] + b[3]) / 2

    def near(a: Box, b: Box) -> bool:
        (ax, ay), (bx, by) = centre(a), centre(b)
        size = (max(a[2] - a[0], a[3] - a[1]) + max(b[2] - b[0], b[3] - b[1])) / 2
        if math.hypot(ax - bx, ay - by) > 3 * size:
            return False
        between = union([a, b])
        return not any(between[0] < x < between[2] and between[1] < y < between[3]
                       for x, y in map(centre, others))

    groups: list[list[int]] = []
    seen: set[int] = set()
    for start in range(len(boxes)):
        if start in seen:
            continue
        group, todo = [], [start]
        seen.add(start)
        while todo:
            k = todo.pop()
            group.append(k)
            for j in range(len(boxes)):
                if j not in seen and near(boxes[k], boxes[j]):
                    seen.add(j)
                    todo.append(j)
        groups.append(sorted(group))
    return groups


def around(target: Box, size: tuple[float, float], gap: float = GAP,
           above_first: bool = False) -> list[Box]:
    """Spots for a `size` (width, height) label beside `target`, in the order they are liked
    (their rank, `SIDES` of them): below (or above first), above, right, left (centred, then
    aligned with either edge), then on its lower half, then on its middle."""
    w, h = size
    left, top, right, bottom = target
    cx, cy = (left + right) / 2, (top + bottom) / 2
    xs = (cx - w / 2, left, right - w)
    below, above = [(x, bottom + gap) for x in xs], [(x, top - gap - h) for x in xs]
    spots = above + below if above_first else below + above
    spots += [(right + gap, cy - h / 2), (left - gap - w, cy - h / 2)]
    spots += [(cx - w / 2, cy), (cx - w / 2, cy - h / 2)]  # on its lower half, on its middle
    return [(x, y, x + w, y + h) for x, y in spots]


@dataclass(frozen=True)
class Request:
    """A label to place: its text and plate size, what it names, how near it must sit."""

    text: str
    size: tuple[float, float]
    targets: tuple[Box, ...]
    reach: float
    kind: str  # "place", "pile", "item", "tag", "reach"
    name: str = ""  # the item label or place it names
    above_first: bool = False


@dataclass
class Placed:
    """One label as laid out: its text, box, what it names and, when it sits away, a leader."""

    text: str
    box: Box
    kind: str  # "place", "pile", "item", "tag", "reach"
    targets: tuple[Box, ...]  # the boxes (or anchor points) it names
    name: str = ""  # the item label or place it names
    leader: tuple[tuple[float, float], tuple[float, float]] | None = None
    near: bool = True  # within its reach of a target and clear of the other labels


@dataclass(frozen=True)
class Ranking:
    """A request's spots ordered by cost, cheapest first: the cost does not change as labels
    are placed (only which spots are free), so it is worked out once per request and field."""

    spots: list[Box]
    boxes: np.ndarray  # the spots as an (n, 4) array
    order: np.ndarray  # spot indices, cheapest first
    nearer: np.ndarray  # per spot: an item of another kind nearer to it than its targets
    bounds: Box  # the field's bounds the candidates were worked out for
    # spot indices, cheapest first, inside `bounds`: all of them, and those not `nearer`
    # (what strict asks for); fixed as labels are placed, so worked out once
    inside: list[int]
    clear: list[int]


@dataclass
class Field:
    """The picture's bounds, the labels placed so far and every item's box with its name."""

    bounds: Box
    items: list[tuple[Box, str]] = field(default_factory=list)
    taken: list[Box] = field(default_factory=list)
    _arrays: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)
    _others: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False)
    # per request: its near spots' and (once asked for) its far spots' ranking
    _rankings: dict[tuple[Request, bool], Ranking] = field(default_factory=dict, init=False,
                                                          repr=False)
    _taken: tuple[list[Box], int, np.ndarray] | None = field(default=None, init=False,
                                                             repr=False)

    def copy(self) -> Field:
        """A field with the same items and labels placed so far, whose labels placed next are
        its own (what depends on the items only is shared: they are not changed)."""
        twin = Field(self.bounds, self.items, list(self.taken))
        twin._arrays, twin._others = self._item_arrays(), self._others
        twin._rankings = self._rankings
        return twin

    def free(self, box: Box) -> bool:
        """Whether `box` lies inside the picture and clear of every label placed."""
        return bool(self._free(np.array([box], float))[0])

    def _item_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The items' boxes (n, 4) and names, as arrays (made once: `items` is not changed)."""
        if self._arrays is None:
            self._arrays = (np.array([b for b, _ in self.items], float).reshape(-1, 4),
                            np.array([n for _, n in self.items], dtype=object))
        return self._arrays

    def _other_boxes(self, name: str) -> np.ndarray:
        """The boxes of the items not called `name` (n, 4), made once per name."""
        others = self._others.get(name)
        if others is None:
            boxes, names = self._item_arrays()
            others = self._others[name] = boxes[names != name]
        return others

    def _free(self, spots: np.ndarray) -> np.ndarray:
        """Per spot (rows of `spots`, boxes): inside the picture and clear of every label."""
        return self._clear_of_labels(spots, self._inside(spots))

    def _inside(self, spots: np.ndarray) -> np.ndarray:
        """Per spot: inside the picture."""
        b = self.bounds
        return ((spots[:, 0] >= b[0]) & (spots[:, 1] >= b[1]) & (spots[:, 2] <= b[2])
                & (spots[:, 3] <= b[3]))

    def _clear_of_labels(self, spots: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """`ok` (not changed) and clear of every label placed, per spot."""
        if self.taken:
            return ok & ~_overlap(spots, self._taken_boxes()).any(axis=1)
        return ok

    def _taken_boxes(self) -> np.ndarray:
        """`taken` as an (n, 4) array, made again only when labels were placed since (`taken`
        only grows, or is replaced)."""
        if self._taken is None or self._taken[0] is not self.taken or (
                self._taken[1] != len(self.taken)):
            self._taken = (self.taken, len(self.taken),
                           np.array(self.taken, float).reshape(-1, 4))
        return self._taken[2]

    def cost(self, spots: np.ndarray, name: str, targets: Sequence[Box], reach: float
             ) -> tuple[np.ndarray, np.ndarray]:
        """How bad each of `spots` is for a label of `name` naming `targets`: items of other
        kinds it covers (as a share of its area) and a nearer other kind count most, then the
        distance; and whether an item of another kind is nearer to it than its targets are."""
        area = np.maximum((spots[:, 2] - spots[:, 0]) * (spots[:, 3] - spots[:, 1]), 1.0)
        mine_boxes = np.array(targets, float)
        own = _distances(spots, mine_boxes).min(axis=1)
        mine = _areas(spots, mine_boxes).sum(axis=1) / area
        others = self._other_boxes(name)
        if len(others):
            covered = _areas(spots, others).sum(axis=1) / area
            nearer = (_distances(spots, others) < own[:, None]).any(axis=1)
        else:
            covered, nearer = np.zeros(len(spots)), np.zeros(len(spots), bool)
        return 4.0 * covered + 2.0 * nearer + 1.0 * mine + own / max(reach, 1.0), nearer

    def place(self, text: str, size: tuple[float, float], targets: Sequence[Box], reach: float,
              kind: str, name: str = "", above_first: bool = False) -> Placed:
        """The best free spot for a label beside one of `targets` (and within `reach` of it);
        farther out with a leader line when there is none; where liked best when nothing is
        free (it then overlaps: the overlay's test shows it)."""
        return self.put(Request(text, size, tuple(targets), reach, kind, name, above_first))

    def put(self, request: Request) -> Placed:
        """`place` for one `request`."""
        text, targets = request.text, request.targets
        close = self._ranking(request, False)
        first = self._first_free(close, request.kind == "item")
        best = close.spots[first] if first is not None else None
        leader, near = None, best is not None
        if best is None:
            far = self._ranking(request, True)
            ranked = self._free_ranked(far)
            # the best whose line crosses no label; else one crossing (not one on a label)
            best = next((far.spots[k] for k in ranked
                         if not self._crosses(_leader(far.spots[k], targets))),
                        far.spots[ranked[0]] if ranked else None)
            if best is None:
                best = close.spots[0]
            else:
                leader = _leader(best, targets)
                # later labels keep clear of the line: small boxes along it are taken
                self.taken += [(x - 1, y - 1, x + 1, y + 1) for x, y in _along(leader, 6.0)]
        self.taken.append(best)
        return Placed(text, best, request.kind, targets, request.name, leader, near)

    def put_all(self, requests: Sequence[Request], tries: int = 4) -> list[Placed]:
        """Every request placed (in their order in the result); a label that found no room
        near its targets goes first on the next try, and the try with fewest such wins."""
        start = list(self.taken)
        order = list(range(len(requests)))
        best: tuple[int, dict[int, Placed], list[Box]] | None = None
        for _ in range(tries):
            self.taken = list(start)
            placed = {k: self.put(requests[k]) for k in order}
            failed = [k for k in order if not placed[k].near]
            # a label on another one is worse than one with a leader line
            score = sum(1 if placed[k].leader else 10 for k in failed)
            if best is None or score < best[0]:
                best = (score, placed, list(self.taken))
            if not failed:
                break
            order = failed + [k for k in order if k not in failed]
        assert best is not None or not requests
        if best is None:
            return []
        self.taken = best[2]
        return [best[1][k] for k in range(len(requests))]

    def _crosses(self, line: tuple[tuple[float, float], tuple[float, float]]) -> bool:
        """Whether `line` runs through a label placed (its own end inside one included)."""
        if not self.taken:
            return False
        points = _along_array(line, 3.0)[1:]
        t = self._taken_boxes()
        x, y = points[:, 0:1], points[:, 1:2]
        return bool(((t[:, 0] <= x) & (x <= t[:, 2]) & (t[:, 1] <= y) & (y <= t[:, 3])).any())

    def _ranking(self, request: Request, far: bool) -> Ranking:
        """The spots for `request` beside its targets (`far`: out to `FAR_RINGS` reaches, for
        a leader line) ranked by cost, worked out on first use."""
        ranking = self._rankings.get((request, far))
        if ranking is None:
            targets, reach = request.targets, request.reach * (FAR_RINGS if far else 1)
            spots, boxes, inside = _spots(targets, request.size, request.reach,
                                          request.above_first, far, self.bounds)
            if spots:
                cost, nearer = self.cost(boxes, request.name, targets, reach)
                score = cost + RANK_COST * (np.arange(len(spots)) % SIDES)
                order = np.argsort(score, kind="stable")
            else:
                order, nearer = np.zeros(0, int), np.zeros(0, bool)
            ranking = self._rankings[request, far] = Ranking(
                spots, boxes, order, nearer, self.bounds, order[inside[order]].tolist(),
                order[(inside & ~nearer)[order]].tolist())
        return ranking

    def _free_ranked(self, ranking: Ranking, strict: bool = False) -> list[int]:
        """Indices of the free spots of `ranking` (with `strict`, of those nearer to no other
        kind than to their own), cheapest first."""
        if not ranking.spots:
            return []
        candidates = self._candidates(ranking, strict)
        if not self.taken or not candidates:
            return candidates
        free = ~_overlap(ranking.boxes[candidates], self._taken_boxes()).any(axis=1)
        return [k for k, ok in zip(candidates, free.tolist(), strict=True) if ok]

    def _candidates(self, ranking: Ranking, strict: bool) -> list[int]:
        """The spots of `ranking` inside the picture (with `strict`, nearer to no other kind
        than to their own), cheapest first."""
        if ranking.bounds == self.bounds:
            return ranking.clear if strict else ranking.inside
        ok = self._inside(ranking.boxes) & (~ranking.nearer if strict else True)
        return ranking.order[ok[ranking.order]].tolist()

    def _first_free(self, ranking: Ranking, strict: bool = False) -> int | None:
        """`_free_ranked(ranking, strict)[0]` (None: no free spot), the first `PROBE`
        candidates checked one by one: array ops on a few dozen boxes cost more in call
        overhead than the plain comparisons (the same ones) of the spot that is free."""
        if not ranking.spots:
            return None
        candidates = self._candidates(ranking, strict)
        taken, spots = self.taken, ranking.spots
        for k in candidates[:PROBE]:
            left, top, right, bottom = spots[k]
            if not any(left < t[2] and t[0] < right and top < t[3] and t[1] < bottom
                       for t in taken):
                return k
        rest = candidates[PROBE:]
        if not rest:
            return None
        free = ~_overlap(ranking.boxes[rest], self._taken_boxes()).any(axis=1)
        return rest[int(free.argmax())] if free.any() else None


@lru_cache(maxsize=SPOTS_KEPT)
def _spots(targets: tuple[Box, ...], size: tuple[float, float], reach: float, above_first: bool,
           far: bool, bounds: Box) -> tuple[list[Box], np.ndarray, np.ndarray]:
    """A request's spots beside its `targets` (`far`: out to `FAR_RINGS` reaches), as boxes
    and an (n, 4) array, and which lie inside `bounds`: kept across pictures, as what does
    not move (places, piles, items left where they were) asks for the same ones again."""
    sites = [union(targets), *targets] if len(targets) > 1 else list(targets)
    if far:
        spots = [s for t in sites for ring in range(2, FAR_RINGS + 1)
                 for s in around(t, size, reach * ring, above_first)]
    else:
        spots = [s for t in sites for g in _gaps(size[1], reach)
                 for s in around(t, size, g, above_first)]
    boxes = np.array(spots, float).reshape(-1, 4)
    b = bounds
    inside = ((boxes[:, 0] >= b[0]) & (boxes[:, 1] >= b[1]) & (boxes[:, 2] <= b[2])
              & (boxes[:, 3] <= b[3]))
    boxes.flags.writeable = inside.flags.writeable = False  # shared: nobody may change them
    return spots, boxes, inside


def _overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)): whether each box of `a` shares an area with each of `b`."""
    return ((a[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < a[:, None, 2])
            & (a[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < a[:, None, 3]))


def _areas(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)): the area each box of `a` shares with each of `b`."""
    w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    return np.maximum(w, 0.0) * np.maximum(h, 0.0)  # (np.clip: the same, slower)


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)): the shortest distance between each box of `a` and each of `b`."""
    dx = np.maximum(0.0, np.maximum(a[:, None, 0] - b[None, :, 2], b[None, :, 0] - a[:, None, 2]))
    dy = np.maximum(0.0, np.maximum(a[:, None, 1] - b[None, :, 3], b[None, :, 1] - a[:, None, 3]))
    return np.hypot(dx, dy)


def _gaps(height: float, reach: float) -> list[float]:
    """Gaps to try between a label and its target: touching, then half a line out to `reach`."""
    steps = max(1, int((reach - GAP) // max(height / 2, 1.0)))
    return [GAP + k * (reach - GAP) / steps for k in range(steps + 1)]


def _along(line: tuple[tuple[float, float], tuple[float, float]], step: float
           ) -> list[tuple[float, float]]:
    """Points every `step` px along `line`, both ends included."""
    (x0, y0), (x1, y1) = line
    n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
    return [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(n + 1)]


def _along_array(line: tuple[tuple[float, float], tuple[float, float]], step: float
                 ) -> np.ndarray:
    """`_along` as an (n, 2) array, made in array ops (the same floats: the same operations)."""
    (x0, y0), (x1, y1) = line
    n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
    k = np.arange(n + 1, dtype=float)
    return np.column_stack([x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n])


def _leader(box: Box, targets: Sequence[Box]) -> tuple[tuple[float, float], tuple[float, float]]:
    """A line from the label's edge to the centre of its nearest target."""
    target = min(targets, key=lambda t: distance(box, t))
    tx, ty = (target[0] + target[2]) / 2, (target[1] + target[3]) / 2
    x = min(max(tx, box[0]), box[2])
    y = min(max(ty, box[1]), box[3])
    return (x, y), (tx, ty)
