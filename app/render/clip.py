"""Motion clips of joint steps: frames from app/render/motion.py, encoded as H.264 MP4 or WebP.

A clip is fully determined by a `ClipStep` (the stored states and actions), the size, the fps and
the highlights of the two stills: its first frame is the Before still and its last frame the After
still at the clip's size (pixel for pixel before encoding), so the After picture serves as the
video's poster.
MP4 is written with PyAV (libx264 ultrafast, yuv420p, one encoder thread, bit-exact flags: the same
step gives the same bytes); where no H.264 encoder is available, an animated WebP (Pillow) is
written. The pages' clips are `clip_size` (at most 640x480 before the table crop); the poster
is the page's larger still.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from typing import Any

import numpy as np
from PIL import Image

from app.domains import get_domain
from app.domains.base import State

CLIP_FORMATS = ("mp4", "webp")
MEDIA_TYPES = {"mp4": "video/mp4", "webp": "image/webp"}
H264_CRF = "23"
H264_PRESET = "ultrafast"  # 2-3x faster than veryfast; the clip is ~2x larger (~110 KiB)
# The pages' clips are rendered at most this large (the frame before the table crop: 640x350
# after it) and scaled up by the browser: a 1280x960 clip costs 3-4x the time to render.
CLIP_SIZE = (640, 480)
WEBP_QUALITY = 80


@dataclass(frozen=True)
class ClipStep:
    """What a step's clip is made of: all of it is stored with the step (nothing new to store)."""

    before: Mapping[str, Any]  # state_to_dict form
    after: Mapping[str, Any]
    robot_action: str
    human_action: str
    robot_blocked: bool

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> ClipStep:
        """From a mapping with keys state_before, state_after, robot_action, human_action,
        robot_blocked (a Step row's fields, or the flow's pending step plus its state before)."""
        return cls(dict(data["state_before"]), dict(data["state_after"]),
                   str(data["robot_action"]), str(data["human_action"]),
                   bool(data["robot_blocked"]))

    def as_dict(self) -> dict[str, Any]:
        """The picklable form handed to render workers."""
        return {"state_before": dict(self.before), "state_after": dict(self.after),
                "robot_action": self.robot_action, "human_action": self.human_action,
                "robot_blocked": self.robot_blocked}

    def states(self, domain: str) -> tuple[State, State]:
        dom = get_domain(domain)
        return dom.state_from_dict(self.before), dom.state_from_dict(self.after)


def clip_cache_key(domain: str, step: ClipStep, width: int, height: int, fps: int,
                   highlight_before: Sequence[str], highlight_after: Sequence[str],
                   fmt: str, view: str = "full") -> tuple[Any, ...]:
    """(domain and renderer version, states, actions, size, fps, highlights, format, view)."""
    from app.render import scene_version

    if fmt not in CLIP_FORMATS:
        raise ValueError(f"clip format {fmt!r}: expected one of {', '.join(CLIP_FORMATS)}")
    before, after = step.states(domain)
    version = scene_version(domain)
    return ("clip", domain, version, before.locations, after.locations, step.robot_action,
            step.human_action, step.robot_blocked, width, height, fps,
            tuple(highlight_before), tuple(highlight_after), fmt, view)


def clip_frames(domain: str, step: ClipStep, width: int, height: int, fps: int | None = None,
                highlight_before: Sequence[str] = (), highlight_after: Sequence[str] = (),
                part: tuple[int, int] = (0, 1), view: str = "full") -> list[Image.Image]:
    """The clip's frames with labels, rendered in this thread's GL context.

    `view` keeps the rows the stills keep (``app.render.view_rows``), so the first and last
    frames equal the Before and After pictures at this size. Those two are drawn exactly as the
    stills are; the frames in between redraw only the box the moving bodies cover then and now
    (`SceneRenderer.render_moving`: equal to a whole frame but for a few edge pixels) and paste
    the labels that stay put, laid out once (`ClipOverlay`).

    `part` (k, n) renders only the k-th of n consecutive runs of frames (the pool splits a clip
    over its workers); the arms' joint angles are still solved from the first frame on, so every
    part poses exactly as the whole clip does. Frames whose pose equals the previous frame's
    are copied, not rendered again (the still start and the tagged end).
    """
    from app.render import view_rows
    from app.render.motion import FPS, LEAD, TAIL, plan_step
    from app.render.overlay import ClipOverlay, draw_overlay
    from app.render.renderer import Box, Frame, scene_renderer

    fps = fps or FPS
    renderer = scene_renderer(domain)
    before, after = step.states(domain)
    plan = plan_step(renderer.scene, renderer.looks, before, after, step.robot_action,
                     step.human_action, step.robot_blocked, renderer.hands)
    q = renderer.rest_qpos(before)
    rows = view_rows(domain, height, view)
    moving = list(dict.fromkeys([h.item for h in plan.hands.values() if h.item]
                                + [s.item for s in plan.settling]))
    geoms = renderer.moving_geoms(moving)
    overlay: ClipOverlay | None = None
    images: list[Image.Image] = []
    last: tuple[Any, ...] | None = None
    previous: tuple[Frame, Box | None] | None = None
    times = plan.times(fps)
    wanted = part_range(len(times), part)
    for k, t in enumerate(times):
        q, holds = renderer.ik.pose(q, plan, t)
        if k not in wanted:
            continue
        final = t >= plan.duration - TAIL - 1e-9
        positions = plan.positions(t, holds)
        if final:  # the still's order: labels are placed in layout order
            positions = {i: positions[i] for i in plan.after}
        key = (final, tuple(q.round(9)), tuple(sorted(positions.items())))
        if key == last:
            images.append(images[-1])
            continue
        # the stills (first and last frames) are drawn whole; a frame in between redraws only
        # the box the moving bodies cover then and now (unless some other item moved)
        still = final or t <= LEAD + 1e-9
        if still or (previous is not None
                     and _others_moved(previous[0].positions, positions, moving)):
            previous = None
        frame, box = renderer.render_moving(positions, q, width, height, rows, geoms,
                                            previous)
        previous = frame, box
        if final:
            image = draw_overlay(frame, renderer.scene, after, highlight_after)
        elif t <= LEAD + 1e-9:  # nothing has moved yet: the Before still
            image = draw_overlay(frame, renderer.scene, before, highlight_before)
        else:
            if overlay is None:
                overlay = ClipOverlay(replace(frame, positions=plan.before), renderer.scene,
                                      before, highlight_before, moving)
            image = overlay.draw(frame)
        images.append(image)
        last = key
    return images


def _others_moved(before: Mapping[str, Any], now: Mapping[str, Any], moving: Sequence[str]
                  ) -> bool:
    """Whether an item not in `moving` is elsewhere in `now` than in `before`."""
    skip = set(moving)
    return any(before.get(i) != now.get(i) for i in set(before) | set(now) if i not in skip)


def clip_size(width: int, height: int) -> tuple[int, int]:
    """The frame size of the pages' clips for stills of `width` x `height`: the same shape, at
    most `CLIP_SIZE`, even (the browser scales the clip to the picture's box)."""
    scale = min(1.0, CLIP_SIZE[0] / width, CLIP_SIZE[1] / height)
    return 2 * max(1, round(width * scale / 2)), 2 * max(1, round(height * scale / 2))


def part_range(count: int, part: tuple[int, int]) -> range:
    """The frame indices of part k of n: consecutive, sizes differing by at most one."""
    k, n = part
    if not 0 <= k < n:
        raise ValueError(f"part {k} of {n}: expected 0 <= k < n")
    return range(count * k // n, count * (k + 1) // n)


@cache
def h264_available() -> bool:
    """Whether PyAV is installed with an H.264 encoder (else clips are animated WebP)."""
    try:
        import av

        av.codec.Codec("libx264", "w")
    except Exception:  # no PyAV, or FFmpeg built without libx264
        return False
    return True


def clip_format() -> str:
    """``mp4`` where H.264 can be encoded here, else ``webp``."""
    return "mp4" if h264_available() else "webp"


def encode_mp4(images: Sequence[Image.Image], fps: int) -> bytes:
    """H.264 in MP4 (yuv420p), deterministic: one thread, bit-exact muxer and codec."""
    import av

    width, height = images[0].size
    if width % 2 or height % 2:
        raise ValueError(f"clip size {width}x{height}: H.264 (yuv420p) needs even sizes")
    buffer = io.BytesIO()
    with av.open(buffer, "w", format="mp4",
                 options={"fflags": "+bitexact"}) as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.codec_context.thread_count = 1
        stream.codec_context.flags |= av.codec.context.Flags.bitexact
        stream.options = {"crf": H264_CRF, "preset": H264_PRESET}
        for image in images:
            out.mux(stream.encode(av.VideoFrame.from_image(image.convert("RGB"))))
        out.mux(stream.encode())
    return buffer.getvalue()


def join_mp4(segments: Sequence[bytes]) -> bytes:
    """MP4 segments of one clip (same encoder settings) as one MP4, remuxed without re-encoding:
    each segment's timestamps follow the previous segment's end."""
    import av

    if len(segments) == 1:
        return segments[0]
    buffer = io.BytesIO()
    with av.open(buffer, "w", format="mp4", options={"fflags": "+bitexact"}) as out, \
            av.open(io.BytesIO(segments[0])) as first:
        stream = out.add_stream_from_template(first.streams.video[0])
        offset = 0
        for segment in segments:
            with av.open(io.BytesIO(segment)) as source:
                end = offset
                for packet in source.demux(source.streams.video[0]):
                    if packet.dts is None:  # the demuxer's end-of-stream marker
                        continue
                    packet.pts += offset
                    packet.dts += offset
                    end = max(end, packet.pts + (packet.duration or 0))
                    packet.stream = stream
                    out.mux(packet)
                offset = end
    return buffer.getvalue()


def encode_webp(images: Sequence[Image.Image], fps: int) -> bytes:
    """Animated WebP, played once (the fallback where no H.264 encoder exists)."""
    buffer = io.BytesIO()
    images[0].save(buffer, "WEBP", save_all=True, append_images=list(images[1:]),
                   duration=round(1000 / fps), loop=1, quality=WEBP_QUALITY, method=0)
    return buffer.getvalue()


def encode_clip(domain: str, step: ClipStep, width: int, height: int, fps: int | None = None,
                highlight_before: Sequence[str] = (), highlight_after: Sequence[str] = (),
                fmt: str = "mp4", part: tuple[int, int] = (0, 1), view: str = "full") -> bytes:
    """Render and encode a step's clip (or part k of n of it, MP4 only: `join_mp4` joins the
    parts) in this thread's GL context, bypassing the cache."""
    from app.render.motion import FPS

    fps = fps or FPS
    if part != (0, 1) and fmt != "mp4":
        raise ValueError(f"clip parts are joined as MP4 only, not {fmt}")
    images = clip_frames(domain, step, width, height, fps, highlight_before, highlight_after,
                         part, view)
    if fmt == "mp4":
        return encode_mp4(images, fps)
    if fmt == "webp":
        return encode_webp(images, fps)
    raise ValueError(f"clip format {fmt!r}: expected one of {', '.join(CLIP_FORMATS)}")


def decode_frames(data: bytes) -> list[np.ndarray]:
    """RGB frames of an encoded clip (MP4 via PyAV, WebP via Pillow): tests and the CLI check."""
    if data[:4] == b"RIFF":
        image = Image.open(io.BytesIO(data))
        frames = []
        for k in range(getattr(image, "n_frames", 1)):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
        return frames
    import av

    with av.open(io.BytesIO(data)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
