"""Headless MuJoCo pictures of domain states: ``render_png``, ``render_jpeg`` (docs/rendering.md).

``state`` is a domain State or its ``state_to_dict`` form. ``highlight`` names the items each agent
just moved: ``("robot:ham", "human:cheese3")`` (plain names are drawn in a neutral colour).
Frames are cached per process; MuJoCo is imported on the first render, not on import.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

from app.domains import get_domain
from app.domains.base import State
from app.render.cache import RenderCache, frame_key

__all__ = [
    "CACHE",
    "FORMATS",
    "VERSION",
    "encode_frame",
    "frame_cache_key",
    "render_image",
    "render_jpeg",
    "render_png",
]

VERSION = "1"  # bump when scenes or the overlay change: it is part of every cache key
FORMATS = ("png", "jpeg")
JPEG_QUALITY = 85
PNG_COMPRESS_LEVEL = 3  # zlib level: 6 (Pillow's default) costs ~3x the time for ~10% smaller files
CACHE = RenderCache()


def as_state(domain_name: str, state: State | Mapping[str, Any]) -> State:
    """`state` as a State (dicts from another process go through the domain's state_from_dict)."""
    return state if isinstance(state, State) else get_domain(domain_name).state_from_dict(state)


def as_highlight(highlight: Sequence[str] | str) -> tuple[str, ...]:
    """`highlight` as a tuple of entries; a lone string is one entry, not its characters."""
    return (highlight,) if isinstance(highlight, str) else tuple(highlight)


def _encode(image: Any, fmt: str) -> bytes:
    buffer = io.BytesIO()
    if fmt == "png":
        image.save(buffer, "PNG", compress_level=PNG_COMPRESS_LEVEL)
    else:
        image.save(buffer, "JPEG", quality=JPEG_QUALITY)
    return buffer.getvalue()


def frame_cache_key(domain_name: str, state: State, width: int, height: int,
                    highlight: Sequence[str], fmt: str) -> tuple[Any, ...]:
    """The cache key of a frame: the domain's and the renderer's VERSION are part of it."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    version = f"{get_domain(domain_name).VERSION}/{VERSION}"
    return frame_key(domain_name, version, state, width, height, highlight, fmt)


def encode_frame(domain_name: str, state: State, width: int, height: int,
                 highlight: Sequence[str], fmt: str) -> bytes:
    """Render and encode one frame in this thread's GL context, bypassing the cache."""
    from app.render.overlay import draw_overlay
    from app.render.renderer import render_frame, scene_module

    frame = render_frame(domain_name, state, width, height)
    image = draw_overlay(frame, scene_module(domain_name), state, highlight)
    return _encode(image, fmt)


def render_image(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
                 height: int = 480, highlight: Sequence[str] = (), fmt: str = "png") -> bytes:
    """Encoded picture of `state` (`fmt` png or jpeg), from the cache when rendered before.

    Callable from any thread: misses are rendered in the process's one render thread.
    """
    state = as_state(domain_name, state)
    highlight = as_highlight(highlight)
    key = frame_cache_key(domain_name, state, width, height, highlight, fmt)
    cached = CACHE.get(key)
    if cached is not None:
        return cached
    from app.render.renderer import in_render_thread

    encoded = in_render_thread(partial(encode_frame, domain_name, state, width, height, highlight,
                                       fmt))
    CACHE.put(key, encoded)
    return encoded


def render_png(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
               height: int = 480, highlight: Sequence[str] = ()) -> bytes:
    """PNG picture of `state` in `domain_name` (lossless: docs, tests, downloads)."""
    return render_image(domain_name, state, width, height, highlight, "png")


def render_jpeg(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
                height: int = 480, highlight: Sequence[str] = ()) -> bytes:
    """JPEG (quality 85) picture of `state`: what the web pages show, ~40x faster to encode."""
    return render_image(domain_name, state, width, height, highlight, "jpeg")
