"""Headless MuJoCo pictures of domain states: ``render_png``, ``render_jpeg`` (docs/rendering.md).

``state`` is a domain State or its ``state_to_dict`` form. ``highlight`` names the items each agent
just moved: ``("robot:ham", "human:cheese3")`` (plain names are drawn in a neutral colour).
``view="table"`` keeps only the rows of the frame the table takes (the scene's ``TABLE_ROWS``), so
the web pages show the items larger; ``"full"`` is the whole frame. Only the rows kept are
rendered (through that slice of the camera's frustum).
Frames are cached per process; MuJoCo is imported on the first render, not on import.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

from app.domains import get_domain, get_plugin
from app.domains.base import State
from app.domains.plugin import Scene
from app.domains.rig import RIG_VERSION
from app.render.cache import RenderCache, frame_key
from app.render_version import VERSION  # in every cache key (bump: see there)

__all__ = [
    "CACHE",
    "FORMATS",
    "VERSION",
    "VIEWS",
    "encode_frame",
    "encode_frames",
    "frame_cache_key",
    "render_image",
    "render_jpeg",
    "render_png",
    "scene_module",
    "scene_version",
]

FORMATS = ("png", "jpeg")
VIEWS = ("full", "table")
JPEG_QUALITY = 85
PNG_COMPRESS_LEVEL = 3  # zlib level: 6 (Pillow's default) costs ~3x the time for ~10% smaller files
CACHE = RenderCache()


def scene_module(domain: str) -> Scene:
    """The scene layer of `domain`'s plugin; MissingLayer (a ValueError) when it has none."""
    return get_plugin(domain).require("scene", why="pictures and clips").scene


def scene_version(domain: str) -> str:
    """The part of every cache key that changes with the domain: rules, scene and renderer."""
    plugin = get_plugin(domain)

    scene = getattr(scene_module(domain), "VERSION", "0")
    return f"{plugin.version}/{scene}/rig{RIG_VERSION}/{VERSION}"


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
                    highlight: Sequence[str], fmt: str, view: str = "full") -> tuple[Any, ...]:
    """The cache key of a frame: the domain's, its scene's and the renderer's VERSION are in it."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if view not in VIEWS:
        raise ValueError(f"view {view!r}: expected one of {', '.join(VIEWS)}")
    version = f"{scene_version(domain_name)}/{view}"
    return frame_key(domain_name, version, state, width, height, highlight, fmt)


def view_rows(domain_name: str, height: int, view: str) -> tuple[int, int]:
    """(top, bottom) pixel rows of a `height` frame that `view` keeps."""
    if view == "full":
        return 0, height
    top, bottom = scene_module(domain_name).TABLE_ROWS
    top, bottom = round(top * height), round(bottom * height)
    return top, bottom - (bottom - top) % 2  # an even height: the clips' H.264 (yuv420p) needs it


def encode_frame(domain_name: str, state: State, width: int, height: int,
                 highlight: Sequence[str], fmt: str, view: str = "full") -> bytes:
    """Render and encode one frame in this thread's GL context, bypassing the cache."""
    return encode_frames(domain_name, state, width, height, (highlight,), fmt, view)[0]


def encode_frames(domain_name: str, state: State, width: int, height: int,
                  highlights: Sequence[Sequence[str]], fmt: str, view: str = "full"
                  ) -> list[bytes]:
    """`state` rendered once and encoded with each of `highlights` (only the overlays differ:
    what they share is laid out once, `draw_overlays`)."""
    # deferred: loads OpenGL, PIL, mujoco
    from app.render.overlay import draw_overlays
    from app.render.renderer import render_frame

    frame = render_frame(domain_name, state, width, height, view_rows(domain_name, height, view))
    scene = scene_module(domain_name)
    return [_encode(image, fmt) for image in draw_overlays(frame, scene, state, highlights)]


def render_image(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
                 height: int = 480, highlight: Sequence[str] = (), fmt: str = "png",
                 view: str = "full") -> bytes:
    """Encoded picture of `state` (`fmt` png or jpeg), from the cache when rendered before.

    Callable from any thread: misses are rendered in the process's one render thread.
    """
    state = as_state(domain_name, state)
    highlight = as_highlight(highlight)
    key = frame_cache_key(domain_name, state, width, height, highlight, fmt, view)
    cached = CACHE.get(key)
    if cached is not None:
        return cached
    # deferred: loads OpenGL, mujoco
    from app.render.renderer import in_render_thread

    encoded = in_render_thread(partial(encode_frame, domain_name, state, width, height, highlight,
                                       fmt, view))
    CACHE.put(key, encoded)
    return encoded


def render_png(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
               height: int = 480, highlight: Sequence[str] = (), view: str = "full") -> bytes:
    """PNG picture of `state` in `domain_name` (lossless: docs, tests, downloads)."""
    return render_image(domain_name, state, width, height, highlight, "png", view)


def render_jpeg(domain_name: str, state: State | Mapping[str, Any], width: int = 640,
                height: int = 480, highlight: Sequence[str] = (), view: str = "full") -> bytes:
    """JPEG (quality 85) picture of `state`: what the web pages show, ~40x faster to encode."""
    return render_image(domain_name, state, width, height, highlight, "jpeg", view)
