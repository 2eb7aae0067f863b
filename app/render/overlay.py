"""Text and highlights drawn over a rendered frame with Pillow, so a layperson can read the scene.

Every item gets a label beside it (in frames at least 360 px high; alike items side by side at
one place share one label, "bread slice ×3"), except on a pile (the sandwich, the pizza), which is
listed bottom to top under the place's name. Labels are placed from the items' projected boxes
and never overlap (app/render/placement.py). Highlighted items get
a coloured frame and a tag naming the agent who moved them: ``"robot:ham"`` (orange),
``"human:cheese3"`` (blue) or plain ``"ham"``; ``"blocked:ham"`` marks the item the robot reached
for and gave way on (a double orange frame, "robot gave way").
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache, lru_cache
from itertools import product
from types import ModuleType

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from app.domains.base import State
from app.domains.common_scene import REACH_MARK, REACH_WORDS, place_tops
from app.render.placement import Box, Field, Placed, Request, clusters, distance, union
from app.render.renderer import Frame

FONT_DIR = "/usr/share/fonts/truetype/dejavu/"
AGENT_COLOURS = {"robot": (255, 128, 0), "human": (0, 150, 255), "blocked": (200, 70, 0),
                 "": (230, 0, 200)}
PLATE_COLOUR = (20, 24, 30, 165)
ITEM_LABEL_MIN_HEIGHT = 360  # smaller frames would be all labels: keep places, piles, highlights
# Item labels are 1/44 of the frame's height: 11.4 px when a 1280x960 table view is shown 640 px
# wide, the smallest picture of the step pages at 1280x900 (docs/participant_flow.md).
ITEM_LABEL_FRACTION = 44
CORNERS = np.array(list(product((-1, 1), repeat=3)), float)  # a box's 8 corners, unit half size
AGENT_TAGS = {"robot": "robot moved", "human": "you moved", "blocked": "robot gave way",
              "": "moved"}
LEGENDS = 16  # legends kept as drawn last, with the pixels they were drawn on (~0.2 MB each)
LEGEND_MARGIN = 4  # px around the legend's box its drawing may touch
# (legend, picture size, text size) -> (the pixels under it, the legend as drawn on them)
_LEGENDS: dict[tuple, tuple[bytes, Image.Image]] = {}
# the who-reaches-what picture (`REACH_MARK`): a place's colour by who reaches it
REACH_COLOURS = {"robot": (235, 110, 0), "human": (0, 120, 220), "both": (135, 60, 190)}

Font = ImageFont.FreeTypeFont | ImageFont.ImageFont
Base = tuple[Field, list[Placed]]  # what every overlay of one frame shares: its field, names
Point = tuple[float, float]
Tag = tuple[str, Box, Placed]  # (agent, the highlight frame's outer box, the tag naming the move)


@cache
def font(size: int, bold: bool = False) -> Font:
    """DejaVu Sans at `size` px, or Pillow's built-in font when DejaVu is not installed."""
    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    try:
        return ImageFont.truetype(FONT_DIR + name, size)
    except OSError:
        return ImageFont.load_default(size)


class Boxes(dict[str, Box]):
    """Items' pixel boxes in one frame, each projected once however many labels read it."""

    def __init__(self, frame: Frame) -> None:
        super().__init__()
        self.frame = frame

    def __missing__(self, item: str) -> Box:
        box = self[item] = item_box(self.frame, item)
        return box


def parse_highlight(entry: str) -> tuple[str, str]:
    """``"robot:ham"`` -> ("robot", "ham"); ``"ham"`` -> ("", "ham")."""
    agent, _, item = entry.rpartition(":")
    return (agent if agent in AGENT_COLOURS else "", item)


def item_box(frame: Frame, item: str) -> Box:
    """Pixel bounding box (left, top, right, bottom) of `item`'s half-extent box."""
    centre = np.asarray(frame.positions[item])
    half = np.asarray(frame.looks[item].size)
    corners = centre + half * CORNERS  # one array op, the same floats as corner by corner
    uv = frame.project(corners)
    return (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())


@lru_cache(maxsize=4096)
def label_plate(text: str, size: int, bold: bool = False,
                colour: tuple[int, int, int, int] = PLATE_COLOUR) -> Image.Image:
    """White `text` on a (translucent dark) plate, drawn once per text and size (text is slow)."""
    f = font(size, bold)
    pad = max(1, size // 6)
    left, top, right, bottom = f.getbbox(text)
    plate = Image.new("RGBA", (int(right - left) + 2 * pad, int(bottom - top) + 2 * pad), colour)
    ImageDraw.Draw(plate).text((pad - left, pad - top), text, font=f, fill=(255, 255, 255, 255))
    return plate


def label_sizes(height: int) -> tuple[int, int]:
    """(item label, place name) font sizes in px for a frame `height` px high."""
    return max(8, round(height / ITEM_LABEL_FRACTION)), max(9, round(height / 34))


def reach(height: int) -> float:
    """How far (px) a label may sit from what it names in a frame `height` px high: one item
    label's line height. Closer than the shelf's spots are to each other (0.14 m, about 90 px at
    1280 px), so a label that near is beside its item, not the next one (issue 23's test)."""
    return float(label_plate("Ag", label_sizes(height)[0]).height)


def draw_overlay(frame: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str] = ()) -> Image.Image:
    """The frame as an image with item labels, place names, pile lists and highlights; the
    legend sits on its bottom rows."""
    return draw_overlays(frame, scene, state, (highlight,))[0]


def draw_overlays(frame: Frame, scene: ModuleType, state: State,
                  highlights: Sequence[Sequence[str]]) -> list[Image.Image]:
    """`draw_overlay` once per highlight: the items' boxes, the place names and pile lists
    are laid out once and the frame converted once (the After picture and the next page's
    untagged one differ only in what the highlight changes)."""
    plain = Image.fromarray(frame.rgb)
    boxes = Boxes(frame)
    base = _base(frame, scene, state, boxes)
    images = []
    for k, highlight in enumerate(highlights):
        image = plain if k == len(highlights) - 1 else plain.copy()
        placed, tags = _layout(frame, scene, state, highlight, boxes=boxes, base=base)
        _draw(image, frame, scene, placed, tags)
        images.append(image)
    return images


def layout(frame: Frame, scene: ModuleType, state: State,
           highlight: Sequence[str] = ()) -> list[Placed]:
    """Every label `draw_overlay` draws on `frame`, with its box and what it names (no pixels
    drawn: the label test reads it)."""
    placed, tags = _layout(frame, scene, state, highlight)
    return placed + [tag for _, _, tag in tags]


def _base(frame: Frame, scene: ModuleType, state: State, boxes: Boxes) -> Base:
    """The field and the place names and pile lists laid out in it: the same whatever the
    highlight (they go first)."""
    field = _field(frame, scene, state, boxes)
    return field, _place_labels(frame, scene, state, field)


def _layout(frame: Frame, scene: ModuleType, state: State, highlight: Sequence[str],
            skip: Sequence[str] = (), boxes: Boxes | None = None, base: Base | None = None
            ) -> tuple[list[Placed], list[Tag]]:
    """Place names and pile lists first, then the tags of what moved (a tag names its item:
    that item gets no other label) and the other items' labels; items in `skip` get none.
    With `REACH_MARK` in `highlight`: the who-reaches-what picture's labels instead.
    `base` (`_base` of this frame, `boxes` its items' boxes) is left as it was."""
    boxes = boxes if boxes is not None else Boxes(frame)
    shared, names = base or _base(frame, scene, state, boxes)
    field, placed = shared.copy(), list(names)
    if REACH_MARK in highlight:
        return placed + _reach_labels(frame, scene, placed, field), []
    tagged = {parse_highlight(h)[1] for h in highlight}
    rings, tags = _tag_requests(frame, highlight, boxes)
    items = _item_requests(frame, scene, state, tagged | set(skip), boxes)
    laid = field.put_all(tags + items)
    return placed + laid[len(tags):], [(a, r, t) for (a, r), t in zip(rings, laid, strict=False)]


class ClipOverlay:
    """The labels of a clip's in-between frames, laid out once for the clip: place names, pile
    lists, the labels of items that stay put; per frame only the moving items' labels (each
    beside its item, not grouped with the alike items it left) and the highlights.

    `first` is any frame of the clip with `positions` where the items start (`state`).
    """

    def __init__(self, first: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str], moving: Sequence[str]) -> None:
        self.scene, self.state, self.highlight = scene, state, tuple(highlight)
        boxes = Boxes(first)
        self.field = _field(first, scene, state, boxes)
        self.plates = _place_labels(first, scene, state, self.field)
        tagged = {parse_highlight(h)[1] for h in highlight}
        self.plates += self.field.put_all(_item_requests(first, scene, state,
                                                         set(moving) | tagged, boxes))
        piled = _piled(scene, state)
        labelled = _items_labelled(scene, first)
        self.moving = [i for i in moving if labelled and i not in piled and i not in tagged]
        self.size = label_sizes(first.frame_height)[0]

    def draw(self, frame: Frame) -> Image.Image:
        """The frame with the clip's fixed labels pasted and the moving ones laid out."""
        image = Image.fromarray(frame.rgb)
        boxes = Boxes(frame)
        field = Field(self.field.bounds, _item_boxes(frame, self.state, boxes),
                      list(self.field.taken))
        rings, tags = _tag_requests(frame, self.highlight, boxes)
        near = reach(frame.frame_height)
        moving = [_item_request(frame.looks[i].label, [boxes[i]], self.size, near)
                  for i in self.moving if i in frame.positions]
        laid = field.put_all(tags + moving)
        _draw(image, frame, self.scene, self.plates + laid[len(tags):],
              [(a, r, t) for (a, r), t in zip(rings, laid, strict=False)])
        return image


def _piled(scene: ModuleType, state: State) -> set[str]:
    return {i for loc, items in state.locations if loc in scene.STACKS for i in items}


def _items_labelled(scene: ModuleType, frame: Frame) -> bool:
    return getattr(scene, "ITEM_LABELS", True) and frame.frame_height >= ITEM_LABEL_MIN_HEIGHT


def _item_boxes(frame: Frame, state: State, boxes: Boxes) -> list[tuple[Box, str]]:
    """Every item of `state` in view, as its pixel box and label (what labels keep clear of)."""
    return [(boxes[i], frame.looks[i].label) for _, items in state.locations
            for i in items if i in frame.positions]


def _field(frame: Frame, scene: ModuleType, state: State, boxes: Boxes) -> Field:
    """The picture's bounds and items, the legend's rows already taken."""
    height, width = frame.rgb.shape[:2]
    field = Field((0.0, 0.0, float(width), float(height)), _item_boxes(frame, state, boxes))
    legend = _legend_box(getattr(scene, "LEGEND", ()), (height, width),
                         label_sizes(frame.frame_height)[1])
    if legend is not None:
        field.taken.append(legend)
    return field


def _place_labels(frame: Frame, scene: ModuleType, state: State, field: Field) -> list[Placed]:
    """Place names (first: the other labels make way for them) and pile lists, laid out in
    `field` (its taken boxes extended)."""
    small, large = label_sizes(frame.frame_height)
    near = reach(frame.frame_height)
    placed: list[Placed] = []
    for place, text in scene.PLACE_LABELS.items():
        if place not in frame.anchors:
            continue
        u, v = frame.project(frame.anchors[place])[0]
        name = field.place(text, label_plate(text, large, True).size, [(u, v, u, v)], near,
                           "place", place)
        placed.append(name)
        if place in scene.STACKS:
            listed = _runs([frame.looks[i].label for i in state.items(place)]) or ["(empty)"]
            above = name.box
            for line in _wrap(listed, 30):
                pile = field.place(line, label_plate(line, small).size, [above], near, "pile",
                                   place)
                placed.append(pile)
                above = pile.box
    return placed


def _item_requests(frame: Frame, scene: ModuleType, state: State,
                   skip: set[str], boxes: Boxes) -> list[Request]:
    """The labels of the items not piled and not in `skip` (none in small frames)."""
    if not _items_labelled(scene, frame):
        return []
    small = label_sizes(frame.frame_height)[0]
    near = reach(frame.frame_height)
    return [_item_request(label, run, small, near)
            for label, run in _label_groups(frame, state, _piled(scene, state) | skip, boxes)]


def _item_request(label: str, boxes: list[Box], size: int, near: float) -> Request:
    """`label` (counted when it names more than one item) beside the items in `boxes`."""
    text = label if len(boxes) == 1 else f"{label} ×{len(boxes)}"
    return Request(text, label_plate(text, size).size, tuple(boxes), near, "item", label)


def _label_groups(frame: Frame, state: State, skip: set[str], boxes: Boxes
                  ) -> list[tuple[str, list[Box]]]:
    """One label per run of alike neighbours at one place: three bread slices side by side on
    the shelf share one "bread slice ×3"; a tomato on another row gets its own label, beside it
    (a shared label between scattered items pointed at neither: issue 23)."""
    groups: dict[tuple[str, str], list[Box]] = {}
    every = []
    for loc, items in state.locations:
        for item in items:
            if item in frame.positions:
                every.append(box := boxes[item])
                if item not in skip:
                    groups.setdefault((loc, frame.looks[item].label), []).append(box)
    runs = [(label, [group[k] for k in run]) for (_, label), group in groups.items()
            for run in clusters(group, [b for b in every if b not in group])]
    # the most crowded first: a run with many neighbours has the fewest free spots
    return sorted(runs, key=lambda r: -_crowding(r[1], groups))


def _crowding(boxes: list[Box], groups: dict[tuple[str, str], list[Box]]) -> int:
    """How many items lie within a box's size of the run `boxes`."""
    around_run = union(boxes)
    size = max(around_run[2] - around_run[0], around_run[3] - around_run[1])
    return sum(1 for others in groups.values() for b in others
               if distance(b, around_run) < size / 2)


def _tag_requests(frame: Frame, highlight: Sequence[str], boxes: Boxes
                  ) -> tuple[list[tuple[str, Box]], list[Request]]:
    """(agent, frame box) and the tag of every highlighted item in view: a coloured frame
    around it and a tag above naming who moved it."""
    small = label_sizes(frame.frame_height)[0]
    rings, tags = [], []
    for entry in highlight:
        agent, item = parse_highlight(entry)
        if item not in frame.positions:
            continue
        ring = _ring(boxes[item], agent, small)
        text = f"{AGENT_TAGS[agent]}: {frame.looks[item].label}"
        rings.append((agent, ring))
        tags.append(Request(text, _tag_plate(text, small, agent).size, (ring,),
                            reach(frame.frame_height), "tag", frame.looks[item].label,
                            above_first=True))
    return rings, tags


def _tag_plate(text: str, size: int, agent: str) -> Image.Image:
    return label_plate(text, size, True, AGENT_COLOURS[agent] + (230,))


def _ring(box: Box, agent: str, size: int) -> Box:
    """The outer edge of the highlight frame drawn around `box`."""
    pad = max(3, size // 2)
    if agent == "blocked":  # two frames outside the mover's: the shape, not only the colour
        pad += max(3, size // 3) + 2 * max(2, size // 4)
    return (box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad)


def _reach_labels(frame: Frame, scene: ModuleType, names: Sequence[Placed], field: Field
                  ) -> list[Placed]:
    """Under every place name, who reaches it ("only the robot", "you and the robot", "only
    you"), in that agent's colour (the page's caption gives the colours' key)."""
    small = label_sizes(frame.frame_height)[0]
    near = reach(frame.frame_height)
    reach_of = getattr(scene, "REACH", {})
    placed = []
    for name in names:
        who = reach_of.get(name.name) if name.kind == "place" else None
        if who is not None:
            text = REACH_WORDS[who]
            placed.append(field.place(text, label_plate(text, small, True).size, [name.box],
                                      near, "reach", who))
    return placed


def _reach_areas(draw: ImageDraw.ImageDraw, frame: Frame, scene: ModuleType) -> None:
    """Each place's top face tinted and outlined in the colour of who reaches it."""
    tops = place_tops(scene.XML)
    width = max(3, label_sizes(frame.frame_height)[0] // 5)
    for place, who in getattr(scene, "REACH", {}).items():
        if place in tops:
            corners = [tuple(p) for p in frame.project(np.array(tops[place]))]
            colour = REACH_COLOURS[who]
            draw.polygon(corners, fill=colour + (70,))
            draw.line([*corners, corners[0]], fill=colour + (255,), width=width, joint="curve")


def _draw(image: Image.Image, frame: Frame, scene: ModuleType, placed: Sequence[Placed],
          tags: Sequence[Tag]) -> None:
    """Leader lines, label plates, the legend along the bottom edge, then the highlights."""
    draw = ImageDraw.Draw(image, "RGBA")
    small, large = label_sizes(frame.frame_height)
    if any(label.kind == "reach" for label in placed):
        _reach_areas(draw, frame, scene)
    for label in placed:
        if label.leader is not None:
            _leader(draw, label.leader, small)
    for label in placed:
        if label.kind == "reach":
            plate = label_plate(label.text, small, True, REACH_COLOURS[label.name] + (235,))
        else:
            plate = label_plate(label.text, large if label.kind == "place" else small,
                                label.kind == "place")
        image.paste(plate, (round(label.box[0]), round(label.box[1])), plate)
    _legend(image, draw, getattr(scene, "LEGEND", ()), large)
    for agent, ring, tag in tags:
        _highlight(draw, ring, agent, small)
        if tag.leader is not None:
            _leader(draw, tag.leader, small)
        plate = _tag_plate(tag.text, small, agent)
        image.paste(plate, (round(tag.box[0]), round(tag.box[1])), plate)


def _leader(draw: ImageDraw.ImageDraw, line: tuple[tuple[float, float], tuple[float, float]],
            size: int) -> None:
    """A white line with a dark edge from a label to its item, a dot on the item."""
    width = max(2, size // 10)
    draw.line(line, fill=PLATE_COLOUR[:3] + (220,), width=width + 2)
    draw.line(line, fill=(255, 255, 255, 255), width=width)
    x, y = line[1]
    r = width + 1
    draw.ellipse((x - r, y - r, x + r, y + r), fill=(255, 255, 255, 255),
                 outline=PLATE_COLOUR[:3] + (255,))


def _highlight(draw: ImageDraw.ImageDraw, ring: Box, agent: str, size: int) -> None:
    """A thick frame in the agent's colour with outer edge `ring` (a double one when blocked)."""
    colour = AGENT_COLOURS[agent] + (255,)
    width = max(2, size // 4)
    pad = max(3, size // 2)
    left, top, right, bottom = ring
    if agent == "blocked":
        gap = 2 * width
        draw.rounded_rectangle(ring, radius=pad + gap, outline=colour, width=width)
        left, top, right, bottom = left + gap, top + gap, right - gap, bottom - gap
    draw.rounded_rectangle((left, top, right, bottom), radius=pad, outline=colour, width=width)


def _legend_box(entries: Sequence[tuple[str, Sequence[Point]]], size: tuple[int, int],
                text_size: int) -> Box | None:
    """The box the legend's plate covers (None: no legend)."""
    if not entries:
        return None
    return _legend_box_of(_frozen(entries), size, text_size)


def _frozen(entries: Sequence[tuple[str, Sequence[Point]]]) -> tuple:
    """`entries` as nested tuples (a cache key)."""
    return tuple((name, tuple(tuple(p) for p in outline)) for name, outline in entries)


@lru_cache(maxsize=64)
def _legend_box_of(entries: tuple, size: tuple[int, int], text_size: int) -> Box:
    """`_legend_box`, measured once per legend and size (text is slow)."""
    height, _ = size
    f = font(text_size)
    icon = text_size * 1.3
    x, y = text_size, height - icon - text_size * 0.8
    total = sum(f.getlength(name) + icon * 2.2 for name, _ in entries) + text_size
    return (x - 4, y - 4, x + total, y + icon + 4)


def _legend(image: Image.Image, draw: ImageDraw.ImageDraw,
            entries: Sequence[tuple[str, Sequence[Point]]], text_size: int) -> None:
    """Shape icons with their names along the bottom edge (block sorting's shapes); pasted as
    drawn before when the pixels under it are the same as then (they mostly are: the table's
    front edge), so the text is rasterised once."""
    size = (image.height, image.width)
    box = _legend_box(entries, size, text_size)
    if box is None:
        return
    region = _legend_region(box, size)
    key = (_frozen(entries), size, text_size)
    under = image.crop(region).tobytes()
    drawn = _LEGENDS.get(key)
    if drawn is not None and drawn[0] == under:
        image.paste(drawn[1], region[:2])
        return
    _draw_legend(draw, entries, box, text_size)
    if len(_LEGENDS) >= LEGENDS:
        _LEGENDS.clear()
    _LEGENDS[key] = (under, image.crop(region))


def _legend_region(box: Box, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """The whole pixels the legend can change: its box and a margin (the outlines' and the
    text's antialiased edges), within the picture."""
    height, width = size
    return (max(0, int(box[0]) - LEGEND_MARGIN), max(0, int(box[1]) - LEGEND_MARGIN),
            min(width, int(box[2]) + 1 + LEGEND_MARGIN),
            min(height, int(box[3]) + 1 + LEGEND_MARGIN))


def _draw_legend(draw: ImageDraw.ImageDraw, entries: Sequence[tuple[str, Sequence[Point]]],
                 box: Box, text_size: int) -> None:
    """The legend's plate, icons and names, drawn."""
    f = font(text_size)
    icon = text_size * 1.3
    x, y = box[0] + 4, box[1] + 4
    draw.rectangle(box, fill=(20, 24, 30, 165))
    for name, outline in entries:
        points = [(x + px * icon, y + py * icon) for px, py in outline]
        draw.polygon(points, fill=(245, 245, 245, 255), outline=(0, 0, 0, 255))
        draw.text((x + icon * 1.3, y + icon / 2), name, font=f, anchor="lm",
                  fill=(255, 255, 255, 255))
        x += draw.textlength(name, font=f) + icon * 2.2


def _runs(labels: Sequence[str]) -> list[str]:
    """Consecutive equal labels as one, counted: ["sauce", "sauce", "ham"] -> ["sauce ×2", "ham"]
    (the order stays: a pile is read bottom to top)."""
    out: list[tuple[str, int]] = []
    for label in labels:
        if out and out[-1][0] == label:
            out[-1] = (label, out[-1][1] + 1)
        else:
            out.append((label, 1))
    return [label if n == 1 else f"{label} ×{n}" for label, n in out]


def _wrap(entries: Sequence[str], width: int) -> list[str]:
    """Comma-separated lines of about `width` characters, never breaking inside an entry."""
    lines: list[str] = []
    for k, entry in enumerate(entries):
        word = entry + ("," if k < len(entries) - 1 else "")
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines
