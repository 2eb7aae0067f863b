"""Text and highlights drawn over a rendered frame with Pillow, so a layperson can read the scene.

Every item gets its label under it, except on a pile (the sandwich, the pizza), which is listed
bottom to top under the place's name. Highlighted items get a coloured frame and a tag naming the
agent who moved them: ``"robot:ham"`` (orange), ``"human:cheese3"`` (blue) or plain ``"ham"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from itertools import product
from types import ModuleType

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from app.domains.base import State
from app.render.renderer import Frame

FONT_DIR = "/usr/share/fonts/truetype/dejavu/"
AGENT_COLOURS = {"robot": (255, 128, 0), "human": (0, 150, 255), "": (230, 0, 200)}
AGENT_TAGS = {"robot": "robot moved", "human": "you moved", "": "moved"}
Font = ImageFont.FreeTypeFont | ImageFont.ImageFont
Box = tuple[float, float, float, float]  # left, top, right, bottom in pixels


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


def text_box(draw: ImageDraw.ImageDraw, xy: tuple[float, float], text: str, size: int,
             taken: list[Box], bold: bool = False, anchor: str = "mt") -> None:
    """`text` on a translucent dark plate at `xy`, nudged down past labels already in `taken`."""
    f = font(size, bold)
    pad = max(1, size // 6)
    x, y = xy
    for _ in range(4):
        left, top, right, bottom = draw.textbbox((x, y), text, font=f, anchor=anchor)
        plate = (left - pad, top - pad, right + pad, bottom + pad)
        if not any(_overlaps(plate, other) for other in taken):
            break
        y += bottom - top + 2 * pad
    taken.append(plate)
    draw.rectangle(plate, fill=(20, 24, 30, 165))
    draw.text((x, y), text, font=f, anchor=anchor, fill=(255, 255, 255, 255))


def draw_overlay(frame: Frame, scene: ModuleType, state: State,
                 highlight: Sequence[str] = ()) -> Image.Image:
    """The frame as an image with item labels, place names, pile lists and highlights."""
    image = Image.fromarray(frame.rgb)
    draw = ImageDraw.Draw(image, "RGBA")
    height = frame.rgb.shape[0]
    small, large = max(8, round(height / 50)), max(9, round(height / 36))
    taken: list[Box] = []
    piled = {i for loc, items in state.locations if loc in scene.STACKS for i in items}
    for item in frame.positions:
        if item not in piled:
            left, _, right, bottom = item_box(frame, item)
            label = frame.looks[item].label
            text_box(draw, ((left + right) / 2, bottom + 1), label, small, taken)
    for place, text in scene.PLACE_LABELS.items():
        if place not in frame.anchors:
            continue
        u, v = frame.project(frame.anchors[place])[0]
        text_box(draw, (u, v), text, large, taken, bold=True)
        if place in scene.STACKS:
            listed = [frame.looks[i].label for i in state.items(place)] or ["(empty)"]
            for k, line in enumerate(_wrap(", ".join(listed), 26)):
                text_box(draw, (u, v + (k + 1.4) * large * 1.25), line, small, taken)
    for entry in highlight:
        agent, item = parse_highlight(entry)
        if item in frame.positions:
            _highlight(draw, item_box(frame, item), agent, small)
    return image


def _highlight(draw: ImageDraw.ImageDraw, box: Box, agent: str,
               size: int) -> None:
    """A thick frame around `box` in the agent's colour, tagged above."""
    pad = max(3, size // 2)
    left, top, right, bottom = box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad
    colour = AGENT_COLOURS[agent]
    draw.rounded_rectangle((left, top, right, bottom), radius=pad, outline=colour + (255,),
                           width=max(2, size // 4))
    f = font(size, True)
    tag = AGENT_TAGS[agent]
    l2, t2, r2, b2 = draw.textbbox(((left + right) / 2, top - 2), tag, font=f, anchor="mb")
    draw.rectangle((l2 - 2, t2 - 2, r2 + 2, b2 + 2), fill=colour + (230,))
    draw.text(((left + right) / 2, top - 2), tag, font=f, anchor="mb", fill=(255, 255, 255, 255))


def _wrap(text: str, width: int) -> list[str]:
    """Greedy word wrap at `width` characters, splitting after commas."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines
