"""Parts every domain scene shares: how an item looks, item bodies as MJCF, slot and stack layout.

A scene is a *view* of a domain state (dm_control style): the static places live in the domain's
``.xml`` file, the platform inserts the standard arm rig at its ``<rig/>`` (app.domains.rig), one
mocap body per item is generated from its `Look`, and a pure ``layout(state)``
maps every item to a position. Nothing here imports MuJoCo; the renderer compiles the XML.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import MappingProxyType

from app.domains.rig import expand

Position = tuple[float, float, float]
HIDDEN: Position = (0.0, -40.0, -5.0)  # behind the camera: items absent from a state
KindLook = tuple[str, tuple[float, float, float], tuple[float, float, float, float], str]
Spread = Callable[[Sequence[str], Position, dict[str, "Look"]], dict[str, Position]]
HAND_DROP = 0.08  # a held item hangs this far below the hand's hold point
# the highlight entry asking for the who-reaches-what picture (app/render/overlay.py draws it;
# the instructions page shows it: issue 23)
REACH_MARK = "reach:places"
REACH_WORDS = {"robot": "only the robot reaches", "both": "you and the robot reach",
               "human": "only you reach"}  # who reaches a place (`reach_places`), in words


@dataclass(frozen=True)
class Look:
    """How one item is drawn, so that items differ by colour *and* shape for a layperson."""

    shape: str  # MJCF geom type: box, cylinder, ellipsoid, mesh
    size: tuple[float, float, float]  # half-extent along x, y, z (cylinder: radius, radius, half-h)
    rgba: tuple[float, float, float, float]
    label: str  # text drawn beside the item
    mesh: str = ""  # asset name when shape == "mesh"

    @property
    def height(self) -> float:
        """Full thickness, used to stack items in placement order."""
        return 2 * self.size[2]


def item_sort_key(item: str) -> tuple[str, int]:
    """Order ``cheese10`` after ``cheese2``: kind first, then instance number."""
    match = re.fullmatch(r"(.*?)(\d+)", item)
    return (match.group(1), int(match.group(2))) if match else (item, 0)


UNKNOWN_KIND: KindLook = ("box", (0.03, 0.03, 0.01), (0.6, 0.6, 0.6, 1.0), "")


def kind_look(item: str, kinds: dict[str, KindLook], label: str | None = None) -> Look:
    """`item`'s look by kind (``cheese3`` -> "cheese 3", or `label`: the participant's words
    from app.domains.names); unknown kinds are grey, named cubes."""
    kind, number = item_sort_key(item)
    if kind not in kinds:
        shape, size, rgba, _ = UNKNOWN_KIND
        return Look(shape, size, rgba, label or item)
    shape, size, rgba, kind_label = kinds[kind]
    if label is not None:
        return Look(shape, size, rgba, label)
    return Look(shape, size, rgba, f"{kind_label} {number}" if number else kind_label)


def all_items(locations: Iterable[tuple[str, Sequence[str]]]) -> tuple[str, ...]:
    """Every item of a state's ``locations``, in a canonical order independent of where it is."""
    return tuple(sorted({i for _, items in locations for i in items}, key=item_sort_key))


def _fmt(values: Iterable[float]) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def item_body(name: str, look: Look) -> ET.Element:
    """A mocap body holding one visual-only geom (no contacts: the scene is never simulated)."""
    body = ET.Element("body", name=name, mocap="true", pos=_fmt(HIDDEN))
    geom = {"name": name, "type": look.shape, "rgba": _fmt(look.rgba)}
    geom.update(contype="0", conaffinity="0", group="1")
    if look.shape == "mesh":
        geom["mesh"] = look.mesh
    elif look.shape == "cylinder":
        geom["size"] = _fmt((look.size[0], look.size[2]))
    else:
        geom["size"] = _fmt(look.size)
    ET.SubElement(body, "geom", geom)
    return body


def rigged(xml_path: Path) -> ET.Element:
    """The parsed scene file, the standard arm rig in place of its ``<rig/>`` (app.domains.rig)."""
    return expand(ET.parse(xml_path).getroot(), xml_path.name)


def scene_xml(xml_path: Path, looks: dict[str, Look]) -> str:
    """The domain's static MJCF, the arm rig inserted, one item body per entry of `looks` added."""
    root = rigged(xml_path)
    worldbody = root.find("worldbody")
    assert worldbody is not None  # rigged() checked it
    taken = {e.get("name") for e in root.iter() if e.get("name")}
    for name in sorted(looks, key=item_sort_key):
        if name in taken:
            raise ValueError(f"item {name!r} clashes with a name in {xml_path.name}")
        worldbody.append(item_body(name, looks[name]))
    return ET.tostring(root, encoding="unicode")


def grid(origin: Position, columns: int, dx: float, dy: float, count: int) -> list[Position]:
    """`count` slot positions filling rows left to right, rows going towards the camera (-y)."""
    x0, y0, z0 = origin
    return [(x0 + (k % columns) * dx, y0 - (k // columns) * dy, z0) for k in range(count)]


def on_slots(items: Sequence[str], slots: Sequence[Position], looks: dict[str, Look],
             overflow_dy: float = 0.1) -> dict[str, Position]:
    """Items standing on `slots` in placement order; extra items wrap onto a row in front."""
    placed = {}
    for k, item in enumerate(items):
        x, y, z = slots[k % len(slots)]
        placed[item] = (x, y - (k // len(slots)) * overflow_dy, z + looks[item].size[2])
    return placed


def stacked(items: Sequence[str], base: Position, looks: dict[str, Look]) -> dict[str, Position]:
    """Items piled on `base` in placement order, first placed at the bottom."""
    x, y, z = base
    placed = {}
    for item in items:
        placed[item] = (x, y, z + looks[item].size[2])
        z += looks[item].height
    return placed


def held(items: Sequence[str], hand: Position, looks: dict[str, Look]) -> dict[str, Position]:
    """Items hanging under a hand, the first one highest (normally at most one is held)."""
    x, y, z = hand
    z -= HAND_DROP
    placed = {}
    for item in items:
        placed[item] = (x, y, z - looks[item].size[2])
        z -= looks[item].height
    return placed


def _pos(element: ET.Element) -> Position:
    x, y, z = (float(v) for v in element.get("pos", "0 0 0").split())
    return (x, y, z)


@cache
def anchors(xml_path: Path) -> Mapping[str, Position]:
    """World positions of the named sites of a scene file: where slots, stacks and hands are.

    Parsed once per file (every layout reads them). Bodies holding anchor sites must not be
    rotated (positions are summed along the body chain).
    """
    found: dict[str, Position] = {}

    def walk(element: ET.Element, offset: Position) -> None:
        for child in element:
            if child.tag == "site" and child.get("name"):
                p = _pos(child)
                found[child.get("name", "")] = tuple(o + q for o, q in zip(offset, p, strict=True))
            elif child.tag == "body":
                if any(child.get(k) for k in ("quat", "euler", "axisangle", "xyaxes", "zaxis")):
                    raise ValueError(f"body {child.get('name')!r}: anchors need unrotated bodies")
                p = _pos(child)
                walk(child, tuple(o + q for o, q in zip(offset, p, strict=True)))

    worldbody = rigged(xml_path).find("worldbody")
    if worldbody is not None:
        walk(worldbody, (0.0, 0.0, 0.0))
    return MappingProxyType(found)


@cache
def place_tops(xml_path: Path) -> Mapping[str, tuple[Position, ...]]:
    """The top face of every top-level body of a scene file, as its 4 corners (world, anticlockwise
    from the back left): the extent in x and y of its box and cylinder geoms, at the top of the
    largest (the shelf, the mat, the bin's floor).
    The who-reaches-what picture outlines the places with them."""
    worldbody = rigged(xml_path).find("worldbody")
    tops: dict[str, tuple[Position, ...]] = {}
    for body in (worldbody if worldbody is not None else ()):
        if body.tag != "body" or not body.get("name"):
            continue
        bx, by, bz = _pos(body)
        boxes = []
        for geom in body.findall("geom"):
            kind = geom.get("type", "sphere")
            size = [float(v) for v in geom.get("size", "0").split()]
            gx, gy, gz = _pos(geom)
            if kind == "box" and len(size) == 3:
                hx, hy, hz = size
            elif kind == "cylinder" and len(size) == 2:
                hx = hy = size[0]
                hz = size[1]
            else:
                continue
            boxes.append((gx - hx, gy - hy, gx + hx, gy + hy, gz + hz))
        if boxes:
            x0, y0 = bx + min(b[0] for b in boxes), by + min(b[1] for b in boxes)
            x1, y1 = bx + max(b[2] for b in boxes), by + max(b[3] for b in boxes)
            z = bz + max(boxes, key=lambda b: (b[2] - b[0]) * (b[3] - b[1]))[4]  # its floor
            tops[body.get("name", "")] = ((x0, y1, z), (x0, y0, z), (x1, y0, z), (x1, y1, z))
    return MappingProxyType(tops)


def reach_places(reach: Mapping[str, Sequence[str]]) -> dict[str, str]:
    """Place -> who reaches it ("robot", "human" or "both") from the rules' agent -> places."""
    robot, human = set(reach.get("robot", ())), set(reach.get("human", ()))
    return {p: "both" if p in robot and p in human else "robot" if p in robot else "human"
            for p in (*reach.get("robot", ()), *reach.get("human", ()))}


def ringed(items: Sequence[str], centre: Position, looks: dict[str, Look],
           rings: Sequence[tuple[float, int]] = ((0.0, 1), (0.055, 6), (0.105, 10))
           ) -> dict[str, Position]:
    """Items spread over a round product (the pizza) in placement order: centre, then rings.

    `rings` are (radius, spots); items beyond the last spot pile on the centre.
    """
    turns = [(r, 2 * math.pi * k / n + r * 20) for r, n in rings for k in range(n)]
    spots = [(r * math.cos(angle), r * math.sin(angle)) for r, angle in turns]
    x, y, z = centre
    placed = {}
    for k, item in enumerate(items):
        dx, dy = spots[k] if k < len(spots) else (0.0, 0.0)
        lift = (k // len(spots)) * 0.02
        placed[item] = (x + dx, y + dy, z + lift + looks[item].size[2])
    return placed


def station_layout(state_locations: Sequence[tuple[str, Sequence[str]]],
                   places: Mapping[str, Position], looks: dict[str, Look], kinds: Sequence[str],
                   product: str, spread: Spread) -> dict[str, Position]:
    """Layout of a storage / workspace / product station (sandwich, pizza).

    Every item has a fixed spot on the storage shelf (ordered by `kinds`, then number) so items
    never jump around there; the workspace fills its slots in placement order; the product
    spreads its items with `spread`; held items hang under the hand.
    """
    rank = {kind: k for k, kind in enumerate(kinds)}
    items = sorted(all_items(state_locations),
                   key=lambda i: (rank.get(item_sort_key(i)[0], len(rank)), item_sort_key(i)))
    home = dict(zip(items, grid(places["storage_slot0"], 4, 0.14, 0.1, len(items)), strict=True))
    slots = [places[k] for k in sorted(places) if k.startswith("workspace_slot")]
    placed: dict[str, Position] = {}
    for location, here in state_locations:
        if location == "storage":
            placed.update({i: (*home[i][:2], home[i][2] + looks[i].size[2]) for i in here})
        elif location == "workspace":
            placed.update(on_slots(here, slots, looks))
        elif location == product:
            placed.update(spread(here, places[f"{product}_base"], looks))
        elif location in ("robot_hand", "human_hand"):
            placed.update(held(here, places[f"{location}_hold"], looks))
        else:
            raise ValueError(f"{product} scene: unknown location {location!r}")
    return placed
