"""Text and highlights drawn over a rendered frame with Pillow, so a layperson can read the scene.

Every kind of item gets its label under it (in frames at least 360 px high; alike items at one
place share one label, "bread slice ×3"), except on a pile (the sandwich, the pizza), which is
listed bottom to top under the place's name. Highlighted items get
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
from app.render.renderer import Frame

FONT_DIR = "/usr/share/fonts/truetype/dejavu/"
AGENT_COLOURS = {"robot": (255, 128, 0), "human": (0, 150, 255), "blocked": (200, 70, 0),
                 "": (230, 0, 200)}
PLATE_COLOUR = (20, 24, 30, 165)
ITEM_LABEL_MIN_HEIGHT = 360  # smaller frames would be all labels: keep places, piles, highlights
# Item labels are 1/44 of the frame's height: 11.4 px when a 1280x960 table view is shown 640 px
# wide, the smallest picture of the step pages at 1280x900 (docs/participant_flow.md).
ITEM_LABEL_FRACTION = 44
AGENT_TAGS = {"robot": "robot moved", "human": "you moved", "blocked": "robot gave way",
              "": "moved"}
Font = ImageFont.FreeTypeFont | ImageFont.ImageFont
Box = tuple[float, float, float, float]  # left, top, right, bottom in pixels
Point = tuple[float, float]
Placed = tuple[Image.Image, tuple[int, int]]  # a label plate and its top left corner


@cache
def font(size: int, bold: bool = False) -> Font:
    """DejaVu Sans at `size` px, or Pillow's built-in font when DejaVu is not installed."""
    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    try:
        return ImageFont.truetype(FONT_DIR + name, size)
    except OSError:
        return ImageFont.load_default(size)


def parse_highlight(entry: str) -> tuple[str, str]:
    """``"robot:ham"`` -> ("robot", "ham"); ``"ham"`` -> ("", "ham")."""
    agent, _, item = entry.rpartition(":")
    return (agent if agent in AGENT_COLOURS else "", item)


def item_box(frame: Frame, item: str) -> Box:
    """Pixel bounding box (left, top, right, bottom) of `item`'s half-extent box."""
    centre = np.asarray(frame.positions[item])
    half = np.asarray(frame.looks[item].size)
    corners = np.array([centre + half * np.array(s) for s in product((-1, 1), repeat=3)])
    uv = frame.project(corners)
    return (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())


def _overlaps(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@lru_cache(maxsize=4096)
def label_plate(text: str, size: int, bold: bool = False) -> Image.Image:
    """White `text` on a translucent dark plate, drawn once per text and size (text is slow)."""
    f = font(size, bold)
    pad = max(1, size // 6)
    left, top, right, bottom = f.getbbox(text)
    plate = Image.new("RGBA", (int(right - left) + 2 * pad, int(bottom - top) + 2 * pad),
                      PLATE_COLOUR)
    ImageDraw.Draw(plate).text((pad - left, pad - top), text, font=f, fill=(255, 255, 255, 255))
    return plate


def place_plate(xy: tuple[float, float], text: str, size: int, taken: list[Box],
                bold: bool = False) -> Placed:
    """`text`'s plate centred under `xy`, nudged down past the plates already in `taken`."""
    plate = label_plate(text, size, bold)
    width, height = plate.size
    x, y = round(xy[0] - width / 2), round(xy[1])
    for _ in range(4):
        box = (x, y, x + width, y + height)
        if not any(_overlaps(box, other) for other in taken):
            break
        y += height
    taken.append(box)
    return plate, (x, y)


def text_box(image: Image.Image, xy: tuple[float, float], text: str, size: int,
             taken: list[Box], bold: bool = False) -> None:
    """`text` centred under `xy` on a plate, nudged down past the plates already in `taken`."""
    plate, at = place_plate(xy, text, size, taken, bold)
    image.paste(plate, at, plate)


def label_sizes(height: int) -> tuple[int, int]:
    """(item label, place name) font sizes in px for a frame `height` px high."""
    return max(8, round(height / ITEM_LABEL_FRACTION)), max(9, round(height / 34))


def draw_overlay(frame: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str] = ()) -> Image.Image:
    """The frame as an image with item labels, place names, pile lists and highlights; the
    legend sits on its bottom rows."""
    image = Image.fromarray(frame.rgb)
    taken: list[Box] = []
    _paste(image, _labels(frame, scene, state, taken))
    _finish(image, frame, scene, highlight, taken)
    return image


class ClipOverlay:
    """The labels of a clip's in-between frames, laid out once for the clip: place names, pile
    lists, the labels of items that stay put; per frame only the moving items' labels (each
    under its item, not grouped with the alike items it left) and the highlights.

    `first` is any frame of the clip with `positions` where the items start (`state`).
    """

    def __init__(self, first: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str], moving: Sequence[str]) -> None:
        self.scene, self.highlight = scene, tuple(highlight)
        self.taken: list[Box] = []
        self.plates = _labels(first, scene, state, self.taken, skip=set(moving))
        piled = _piled(scene, state)
        labelled = _items_labelled(scene, first)
        self.moving = [i for i in moving if labelled and i not in piled]
        self.size = label_sizes(first.frame_height)[0]

    def draw(self, frame: Frame) -> Image.Image:
        """The frame with the clip's fixed labels pasted and the moving ones laid out."""
        image = Image.fromarray(frame.rgb)
        _paste(image, self.plates)
        taken = list(self.taken)
        for item in self.moving:
            if item in frame.positions:
                left, _, right, low = item_box(frame, item)
                plate, at = place_plate(((left + right) / 2, low + 1), frame.looks[item].label,
                                        self.size, taken)
                image.paste(plate, at, plate)
        _finish(image, frame, self.scene, self.highlight, taken)
        return image


def _piled(scene: ModuleType, state: State) -> set[str]:
    return {i for loc, items in state.locations if loc in scene.STACKS for i in items}


def _items_labelled(scene: ModuleType, frame: Frame) -> bool:
    return getattr(scene, "ITEM_LABELS", True) and frame.frame_height >= ITEM_LABEL_MIN_HEIGHT


def _paste(image: Image.Image, plates: Sequence[Placed]) -> None:
    for plate, at in plates:
        image.paste(plate, at, plate)


def _labels(frame: Frame, scene: ModuleType, state: State, taken: list[Box],
            skip: set[str] | frozenset[str] = frozenset()) -> list[Placed]:
    """Place names (first: item labels make way for them), pile lists and item labels, laid
    out against the boxes in `taken` (extended); items in `skip` get none."""
    small, large = label_sizes(frame.frame_height)
    plates: list[Placed] = []
    for place, text in scene.PLACE_LABELS.items():
        if place not in frame.anchors:
            continue
        u, v = frame.project(frame.anchors[place])[0]
        plates.append(place_plate((u, v), text, large, taken, bold=True))
        if place in scene.STACKS:
            listed = _runs([frame.looks[i].label for i in state.items(place)]) or ["(empty)"]
            for k, line in enumerate(_wrap(listed, 30)):
                plates.append(place_plate((u, v + large * 1.35 + k * small * 1.4), line, small,
                                          taken))
    if _items_labelled(scene, frame):
        for label, boxes in _label_groups(frame, state, _piled(scene, state) | skip):
            left, right = min(b[0] for b in boxes), max(b[2] for b in boxes)
            low = max(b[3] for b in boxes)
            text = label if len(boxes) == 1 else f"{label} ×{len(boxes)}"
            plates.append(place_plate(((left + right) / 2, low + 1), text, small, taken))
    return plates


def _finish(image: Image.Image, frame: Frame, scene: ModuleType, highlight: Sequence[str],
            taken: list[Box]) -> None:
    """The legend along the image's bottom edge, then the highlights with their tags."""
    draw = ImageDraw.Draw(image, "RGBA")
    small, large = label_sizes(frame.frame_height)
    _legend(draw, getattr(scene, "LEGEND", ()), (image.height, image.width), large)
    for entry in highlight:
        agent, item = parse_highlight(entry)
        if item in frame.positions:
            tag = f"{AGENT_TAGS[agent]}: {frame.looks[item].label}"
            _highlight(draw, item_box(frame, item), agent, tag, small, taken)


def _label_groups(frame: Frame, state: State, skip: set[str]) -> list[tuple[str, list[Box]]]:
    """One label per kind and place: items that look alike side by side (three bread slices on
    the shelf) share one "bread slice ×3" under them instead of three crowded labels."""
    groups: dict[tuple[str, str], list[Box]] = {}
    for loc, items in state.locations:
        for item in items:
            if item in frame.positions and item not in skip:
                key = (loc, frame.looks[item].label)
                groups.setdefault(key, []).append(item_box(frame, item))
    return [(label, boxes) for (_, label), boxes in groups.items()]


def _highlight(draw: ImageDraw.ImageDraw, box: Box, agent: str, tag: str, size: int,
               taken: list[Box]) -> None:
    """A thick frame around `box` in the agent's colour, tagged above (past other tags)."""
    pad = max(3, size // 2)
    if agent == "blocked":  # two frames outside the mover's: the shape, not only the colour
        pad += max(3, size // 3)
    left, top, right, bottom = box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad
    colour = AGENT_COLOURS[agent]
    width = max(2, size // 4)
    draw.rounded_rectangle((left, top, right, bottom), radius=pad, outline=colour + (255,),
                           width=width)
    if agent == "blocked":
        gap = 2 * width
        left, top, right, bottom = left - gap, top - gap, right + gap, bottom + gap
        draw.rounded_rectangle((left, top, right, bottom), radius=pad + gap,
                               outline=colour + (255,), width=width)
    f = font(size, True)
    x, y = (left + right) / 2, top - 2
    for _ in range(4):
        l2, t2, r2, b2 = draw.textbbox((x, y), tag, font=f, anchor="mb")
        plate = (l2 - 2, t2 - 2, r2 + 2, b2 + 2)
        if not any(_overlaps(plate, other) for other in taken[-2:]):
            break
        y -= b2 - t2 + 4
    taken.append(plate)
    draw.rectangle(plate, fill=colour + (230,))
    draw.text((x, y), tag, font=f, anchor="mb", fill=(255, 255, 255, 255))


def _legend(draw: ImageDraw.ImageDraw, entries: Sequence[tuple[str, Sequence[Point]]],
            size: tuple[int, int], text_size: int) -> None:
    """Shape icons with their names along the bottom edge (block sorting's shapes)."""
    if not entries:
        return
    height, width = size
    f = font(text_size)
    icon = text_size * 1.3
    x, y = text_size, height - icon - text_size * 0.8
    labels = [e[0] for e in entries]
    total = sum(draw.textlength(t, font=f) + icon * 2.2 for t in labels) + text_size
    draw.rectangle((x - 4, y - 4, x + total, y + icon + 4), fill=(20, 24, 30, 165))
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
