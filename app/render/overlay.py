"""Text and highlights drawn over a rendered frame with Pillow, so a layperson can read the scene.

Every item gets its label under it (in frames at least 360 px high), except on a pile (the
sandwich, the pizza), which is listed bottom to top under the place's name. Highlighted items get
a coloured frame and a tag naming the agent who moved them: ``"robot:ham"`` (orange),
``"human:cheese3"`` (blue) or plain ``"ham"``.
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
AGENT_COLOURS = {"robot": (255, 128, 0), "human": (0, 150, 255), "": (230, 0, 200)}
PLATE_COLOUR = (20, 24, 30, 165)
ITEM_LABEL_MIN_HEIGHT = 360  # smaller frames would be all labels: keep places, piles, highlights
AGENT_TAGS = {"robot": "robot moved", "human": "you moved", "": "moved"}
Font = ImageFont.FreeTypeFont | ImageFont.ImageFont
Box = tuple[float, float, float, float]  # left, top, right, bottom in pixels
Point = tuple[float, float]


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


def text_box(image: Image.Image, xy: tuple[float, float], text: str, size: int,
             taken: list[Box], bold: bool = False) -> None:
    """`text` centred under `xy` on a plate, nudged down past the plates already in `taken`."""
    plate = label_plate(text, size, bold)
    width, height = plate.size
    x, y = round(xy[0] - width / 2), round(xy[1])
    for _ in range(4):
        box = (x, y, x + width, y + height)
        if not any(_overlaps(box, other) for other in taken):
            break
        y += height
    taken.append(box)
    image.paste(plate, (x, y), plate)


def draw_overlay(frame: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str] = ()) -> Image.Image:
    """The frame as an image with item labels, place names, pile lists and highlights."""
    image = Image.fromarray(frame.rgb)
    draw = ImageDraw.Draw(image, "RGBA")
    height = frame.rgb.shape[0]
    small, large = max(8, round(height / 50)), max(9, round(height / 36))
    taken: list[Box] = []
    piled = {i for loc, items in state.locations if loc in scene.STACKS for i in items}
    labelled = getattr(scene, "ITEM_LABELS", True) and height >= ITEM_LABEL_MIN_HEIGHT
    for item in frame.positions if labelled else ():
        if item not in piled:
            left, _, right, bottom = item_box(frame, item)
            label = frame.looks[item].label
            text_box(image, ((left + right) / 2, bottom + 1), label, small, taken)
    for place, text in scene.PLACE_LABELS.items():
        if place not in frame.anchors:
            continue
        u, v = frame.project(frame.anchors[place])[0]
        text_box(image, (u, v), text, large, taken, bold=True)
        if place in scene.STACKS:
            listed = [frame.looks[i].label for i in state.items(place)] or ["(empty)"]
            for k, line in enumerate(_wrap(", ".join(listed), 26)):
                text_box(image, (u, v + (k + 1.4) * large * 1.25), line, small, taken)
    _legend(draw, getattr(scene, "LEGEND", ()), frame.rgb.shape[:2], large)
    for entry in highlight:
        agent, item = parse_highlight(entry)
        if item in frame.positions:
            tag = f"{AGENT_TAGS[agent]}: {frame.looks[item].label}"
            _highlight(draw, item_box(frame, item), agent, tag, small, taken)
    return image


def _highlight(draw: ImageDraw.ImageDraw, box: Box, agent: str, tag: str, size: int,
               taken: list[Box]) -> None:
    """A thick frame around `box` in the agent's colour, tagged above (past other tags)."""
    pad = max(3, size // 2)
    left, top, right, bottom = box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad
    colour = AGENT_COLOURS[agent]
    draw.rounded_rectangle((left, top, right, bottom), radius=pad, outline=colour + (255,),
                           width=max(2, size // 4))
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


def _wrap(text: str, width: int) -> list[str]:
    """Greedy word wrap at `width` characters, splitting after commas."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines
