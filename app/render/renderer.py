"""Domain state -> RGB pixels with MuJoCo, one GL context per thread holding every domain's scene.

A GL context is bound to the thread that made it (EGL_BAD_ACCESS from any other), so contexts and
the scenes compiled into them live in thread-local storage; the worker pool gives each process
one thread and so one context. Mesa serialises contexts inside a process: use processes, not
threads, for throughput (app/render/pool.py).
"""

from __future__ import annotations

import atexit
import logging
import os
import queue
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from functools import cache
from itertools import product
from typing import TypeVar

import numpy as np
from OpenGL import GL

from app.domains import get_domain, hands_of
from app.domains.base import State
from app.domains.common_scene import HIDDEN, Look, Position, all_items, scene_xml
from app.render import scene_module
from app.render.motion import ArmIK, rest_slide
from app.render.probe import select_backend

__all__ = ["Frame", "SceneRenderer", "render_frame", "scene_module"]

select_backend()  # MUJOCO_GL must be set before the first `import mujoco`

import mujoco  # noqa: E402

log = logging.getLogger(__name__)
T = TypeVar("T")

MAX_WIDTH, MAX_HEIGHT = 1280, 960  # the offscreen buffer every scene file declares
CAMERA = "front"
_local = threading.local()
_logged = threading.Lock()
_gl_info: dict[str, str] = {}
Box = tuple[int, int, int, int]  # left, top, right, bottom pixels of a whole frame
_CORNERS = np.array(list(product((-1.0, 1.0), repeat=3)))  # a box's corners, per half extent
BACKGROUNDS = 4  # empty-scene frames kept per scene: one per size and view in use (~2.7 MB each)
# What one more render pass costs, in pixels rendered (llvmpipe: ~0.9 ms a pass, ~17 ns a pixel):
# two boxes are rendered as one when that covers fewer than this many extra pixels.
PASS_PIXELS = 50_000
# Shadows and reflections are never drawn (each would double a pass on llvmpipe); with either on,
# a moved item would change pixels outside its box and a still is rendered whole (`boxes_suffice`).
SHADOWS = False
REFLECTIONS = False


@cache
def domain_items(domain: str) -> tuple[str, ...]:
    """Every item appearing in any initial state of `domain`: the scene has one body for each."""
    dom = get_domain(domain)
    found: set[str] = set()
    for which in dom.initial_state_ids:
        found.update(all_items(dom.initial_state(which).locations))
    return all_items([("", tuple(found))])


@dataclass(frozen=True)
class Background:
    """The scene with no item in view and the arms at rest, fingers open: its pixels and where
    every geom was (a still renders again only around what is posed otherwise)."""

    rgb: np.ndarray
    xpos: np.ndarray  # geom_xpos (ngeom, 3)
    xmat: np.ndarray  # geom_xmat (ngeom, 9)
    view: np.ndarray  # the lights' and cameras' poses: a still with others is rendered whole


@dataclass
class Frame:
    """What the overlay needs of one render: pixels, where items are and how to project points.

    `rgb` holds the rows `top` .. `top + len(rgb)` of a frame `height` rows high (a view's
    crop is rendered on its own, not cut out of a whole frame); `project` gives pixels of `rgb`.
    """

    rgb: np.ndarray
    positions: dict[str, Position]
    looks: dict[str, Look]
    anchors: dict[str, np.ndarray]  # label sites, world coordinates
    camera_pos: np.ndarray
    camera_mat: np.ndarray  # columns: camera right, up, backwards
    fovy: float
    top: int = 0
    height: int = 0  # the whole frame's rows (0: as many as rgb has)

    @property
    def frame_height(self) -> int:
        """Rows of the whole frame (label sizes follow it, not the crop's)."""
        return self.height or self.rgb.shape[0]

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of world points (n, 3), v downwards, in `rgb`."""
        width, height = self.rgb.shape[1], self.frame_height
        local = (np.atleast_2d(points) - self.camera_pos) @ self.camera_mat
        focal = (height / 2) / np.tan(np.radians(self.fovy) / 2)
        depth = np.maximum(-local[:, 2], 1e-6)
        return np.column_stack([width / 2 + focal * local[:, 0] / depth,
                                height / 2 - self.top - focal * local[:, 1] / depth])


class SceneRenderer:
    """One domain's compiled scene and its MuJoCo render context inside the current GL context."""

    def __init__(self, domain: str, looks: dict[str, Look] | None = None) -> None:
        self.domain = domain
        self.scene = scene_module(domain)
        self.looks = looks or {i: self.scene.look(i) for i in domain_items(domain)}
        self.model = mujoco.MjModel.from_xml_string(scene_xml(self.scene.XML, self.looks))
        self.data = mujoco.MjData(self.model)
        self.mocap = {i: int(self.model.body_mocapid[self.model.body(i).id]) for i in self.looks}
        gl_context().make_current()
        self.context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        self.vscene = mujoco.MjvScene(self.model, maxgeom=10 * self.model.ngeom + 100)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = self.model.camera(CAMERA).id
        self.perturb = mujoco.MjvPerturb()
        self.label_sites = {self.model.site(k).name.removeprefix("label_"): k
                            for k in range(self.model.nsite)
                            if self.model.site(k).name.startswith("label_")}
        self._ik = None
        self._backgrounds: OrderedDict[tuple[int, int, int, int], Background] = OrderedDict()
        root = self.model.body_rootid[self.model.geom_bodyid]
        self._item_geom = self.model.body_mocapid[root] >= 0  # per geom: part of an item
        self.boxes_suffice = boxes_suffice(self.model, self.option)
        if not self.boxes_suffice:
            log.info("scene of %r: stills and clip frames rendered whole (%s)", domain,
                     box_leaks(self.model, self.option)[0])

    @property
    def ik(self):
        """The arms' inverse kinematics on this scene's model (app/render/motion.py)."""
        if self._ik is None:
            self._ik = ArmIK(self.model)
        return self._ik

    def rest_qpos(self, state: State) -> np.ndarray:
        """Both arms at rest, the robot's fingers closed on what it holds in `state`."""
        return self.ik.rest_qpos(rest_slide(state, self.looks, self.hands["robot"]))

    @property
    def hands(self) -> dict[str, str]:
        """Which location of the domain's states is whose hand (the rules' `hands`)."""
        return hands_of(get_domain(self.domain))

    def place(self, positions: dict[str, Position], qpos: np.ndarray) -> None:
        """Put every item body at its position (absent items out of view) and the arms at qpos."""
        unknown = set(positions) - set(self.mocap)
        if unknown:
            raise ValueError(f"scene of {self.domain!r}: no body for items {sorted(unknown)}")
        for item, k in self.mocap.items():
            self.data.mocap_pos[k] = positions.get(item, HIDDEN)
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def pose(self, state: State) -> dict[str, Position]:
        """Move every item body to where `state` puts it, the arms to rest; returns positions."""
        positions = self.scene.layout(state)
        self.place(positions, self.rest_qpos(state))
        return positions

    def render(self, state: State, width: int, height: int,
               rows: tuple[int, int] | None = None) -> Frame:
        """Pixels of `state` seen from the scene's front camera, with what the overlay needs;
        only `rows` (top, bottom) of the frame when given.

        The empty scene is rendered once per size and view; a still renders again only the box
        around its items (and any arm geom posed otherwise, the robot's fingers), through that
        slice of the frustum, into a copy of it: nothing else differs (no shadows, no
        reflections, fixed lights and camera). A third of the pixels, equal to a whole frame's
        but for a few edge pixels rounded the other way (`render_moving` does the same).
        """
        self._check_size(width, height)
        positions = self.pose(state)
        return self.compose(positions, self.data.qpos.copy(), width, height, rows)

    def compose(self, positions: dict[str, Position], qpos: np.ndarray, width: int,
                height: int, rows: tuple[int, int] | None = None) -> Frame:
        """`render` of a pose: the background with the box of what differs from it rendered
        again (the clips' first and last frames come from here too: they equal the stills)."""
        top, bottom = rows or (0, height)
        if not 0 <= top < bottom <= height:
            raise ValueError(f"rows {top}..{bottom} of a frame {height} rows high")
        if not self.boxes_suffice:
            return self.draw(positions, width, height, (top, bottom))
        background = self._background(width, height, (top, bottom), positions, qpos)
        boxes = self._changed_boxes(background, width, height, (top, bottom))
        if boxes is None:
            return self.draw(positions, width, height, (top, bottom))
        rgb = background.rgb.copy()
        for x0, y0, x1, y1 in boxes:
            rgb[y0 - top:y1 - top, x0:x1] = self._pixels(width, height, (x0, y0, x1, y1))
        return self._frame(rgb, positions, top, height)

    def _background(self, width: int, height: int, rows: tuple[int, int],
                    positions: dict[str, Position], qpos: np.ndarray) -> Background:
        """The empty scene at this size and view, rendered on first use (a few kept, LRU);
        the scene is left posed at `positions`, `qpos`."""
        key = (width, height, *rows)
        background = self._backgrounds.get(key)
        if background is None:
            self.place({}, self.ik.rest_qpos(0.0))
            background = Background(self._pixels(width, height, (0, rows[0], width, rows[1])),
                                    self.data.geom_xpos.copy(), self.data.geom_xmat.copy(),
                                    self._view())
            self._backgrounds[key] = background
            while len(self._backgrounds) > BACKGROUNDS:
                self._backgrounds.popitem(last=False)
            self.place(positions, qpos)
        self._backgrounds.move_to_end(key)
        return background

    def _changed_boxes(self, background: Background, width: int, height: int,
                       rows: tuple[int, int]) -> list[Box] | None:
        """Pixel boxes covering where the scene as posed now can differ from `background`:
        every geom posed otherwise, where it is now and (an arm's) where it was; near boxes
        merged (`PASS_PIXELS`). None: not known (a geom behind the camera)."""
        d = self.data
        if not np.array_equal(self._view(), background.view):  # a light on a moving body
            return None
        moved = np.flatnonzero((d.geom_xpos != background.xpos).any(axis=1)
                               | (d.geom_xmat != background.xmat).any(axis=1))
        now = self._body_boxes(moved, d.geom_xpos, d.geom_xmat, width, height, rows)
        arms = moved[~self._item_geom[moved]]  # the items were out of view in the background
        was = self._body_boxes(arms, background.xpos, background.xmat, width, height, rows)
        if now is None or was is None:
            return None
        return merged_boxes(now + was, PASS_PIXELS)

    def _view(self) -> np.ndarray:
        """The lights' and cameras' poses as posed now (fixed in the shipped scenes)."""
        d = self.data
        return np.concatenate([d.light_xpos.ravel(), d.light_xdir.ravel(), d.cam_xpos.ravel(),
                               d.cam_xmat.ravel()])

    def _corners_in_pixels(self, geoms: np.ndarray, xpos: np.ndarray, xmat: np.ndarray,
                           width: int, height: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(u, v) pixel coordinates, one row of 8 per geom, of the corners of `geoms`' bounding
        boxes posed at `xpos`, `xmat`, through the front camera; None when one is behind it."""
        m, d = self.model, self.data
        aabb = m.geom_aabb[geoms]
        local = aabb[:, None, :3] + aabb[:, None, 3:] * _CORNERS[None]
        mats = xmat[geoms].reshape(-1, 3, 3)
        world = xpos[geoms][:, None, :] + np.einsum("gij,gkj->gki", mats, local)
        cam = self.camera.fixedcamid
        seen = (world.reshape(-1, 3) - d.cam_xpos[cam]) @ d.cam_xmat[cam].reshape(3, 3)
        depth = -seen[:, 2]
        if (depth < 1e-3).any():
            return None
        focal = (height / 2) / np.tan(np.radians(m.cam_fovy[cam]) / 2)
        u = (width / 2 + focal * seen[:, 0] / depth).reshape(len(geoms), -1)
        v = (height / 2 - focal * seen[:, 1] / depth).reshape(len(geoms), -1)
        return u, v

    def _body_boxes(self, geoms: np.ndarray, xpos: np.ndarray, xmat: np.ndarray, width: int,
                    height: int, rows: tuple[int, int]) -> list[Box] | None:
        """Per body (an item, an arm) of `geoms` posed at `xpos`, `xmat`: the pixels, within
        `rows`, its geoms can cover (as `pixel_box`); none for one out of the view. None when
        one is not in front of the camera."""
        m = self.model
        if len(geoms) == 0:
            return []
        projected = self._corners_in_pixels(geoms, xpos, xmat, width, height)
        if projected is None:
            return None
        u, v = projected
        bodies, which = np.unique(m.body_rootid[m.geom_bodyid[geoms]], return_inverse=True)
        lo_u, lo_v = np.full(len(bodies), np.inf), np.full(len(bodies), np.inf)
        hi_u, hi_v = np.full(len(bodies), -np.inf), np.full(len(bodies), -np.inf)
        np.minimum.at(lo_u, which, u.min(axis=1))
        np.minimum.at(lo_v, which, v.min(axis=1))
        np.maximum.at(hi_u, which, u.max(axis=1))
        np.maximum.at(hi_v, which, v.max(axis=1))
        boxes = []
        for k in range(len(bodies)):
            left = max(0, int(np.floor(lo_u[k])) - 2)
            right = min(width, int(np.ceil(hi_u[k])) + 2)
            top = max(rows[0], int(np.floor(lo_v[k])) - 2)
            bottom = min(rows[1], int(np.ceil(hi_v[k])) + 2)
            if left < right and top < bottom:
                boxes.append((left, top, right, bottom))
        return boxes

    def projection(self, state: State, width: int, height: int,
                   rows: tuple[int, int] | None = None) -> Frame:
        """What `render` gives but the pixels (black, none drawn): where items are and how
        points project, for laying labels out without rendering (the label test)."""
        self._check_size(width, height)
        top, bottom = rows or (0, height)
        positions = self.pose(state)
        return self._frame(np.zeros((bottom - top, width, 3), np.uint8), positions, top, height)

    @staticmethod
    def _check_size(width: int, height: int) -> None:
        if not (0 < width <= MAX_WIDTH and 0 < height <= MAX_HEIGHT):
            raise ValueError(f"size {width}x{height}: allowed up to {MAX_WIDTH}x{MAX_HEIGHT}")

    def draw(self, positions: dict[str, Position], width: int, height: int,
             rows: tuple[int, int] | None = None) -> Frame:
        """Render the posed scene from the front camera: rows `rows` of a width x height frame.

        A band of rows is rendered through the matching slice of the camera's frustum, so it
        costs only its own pixels and equals those rows of the whole frame (but for a few edge
        pixels rounded the other way).
        """
        top, bottom = rows or (0, height)
        if not 0 <= top < bottom <= height:
            raise ValueError(f"rows {top}..{bottom} of a frame {height} rows high")
        return self._frame(self._pixels(width, height, (0, top, width, bottom)), positions,
                           top, height)

    def render_moving(self, positions: dict[str, Position], qpos: np.ndarray, width: int,
                      height: int, rows: tuple[int, int] | None, geoms: np.ndarray,
                      previous: tuple[Frame, Box | None] | None = None
                      ) -> tuple[Frame, Box | None]:
        """A clip frame and the pixel box its moving `geoms` cover (None: not known).

        With `previous` (the clip's previous frame at this size and its box), only the box
        covering the moving geoms then and now is rendered again, into a copy of that frame:
        nothing else can have changed (no shadows, no reflections, fixed lights and camera).
        The box is rendered through its slice of the frustum, like a view's rows.
        """
        self._check_size(width, height)
        self.place(positions, qpos)
        top, bottom = rows or (0, height)
        box = self.pixel_box(geoms, width, height, (top, bottom))
        if previous is None or box is None or previous[1] is None or not self.boxes_suffice:
            return self.compose(positions, qpos, width, height, (top, bottom)), box
        frame, before = previous
        x0, y0 = min(box[0], before[0]), min(box[1], before[1])
        x1, y1 = max(box[2], before[2]), max(box[3], before[3])
        rgb = frame.rgb.copy()
        if x0 < x1 and y0 < y1:
            rgb[y0 - top:y1 - top, x0:x1] = self._pixels(width, height, (x0, y0, x1, y1))
        return self._frame(rgb, positions, top, height), box

    def moving_geoms(self, items: Iterable[str]) -> np.ndarray:
        """Geom ids of both arms' moving links (every geom behind a joint) and of `items`."""
        m = self.model
        bodies = {int(m.body(i).id) for i in items}
        return np.array([g for g in range(m.ngeom)
                         if int(m.geom_bodyid[g]) in bodies
                         or (m.body_weldid[m.geom_bodyid[g]] != 0
                             and m.body_mocapid[m.geom_bodyid[g]] < 0)], dtype=int)

    def pixel_box(self, geoms: np.ndarray, width: int, height: int,
                  rows: tuple[int, int]) -> Box | None:
        """(left, top, right, bottom) pixels of the frame, within `rows`, that `geoms` as posed
        now can cover (their bounding boxes projected, 2 px margin); None when one is not in
        front of the camera."""
        return self._box_of(geoms, self.data.geom_xpos, self.data.geom_xmat, width, height,
                            rows)

    def _box_of(self, geoms: np.ndarray, xpos: np.ndarray, xmat: np.ndarray, width: int,
                height: int, rows: tuple[int, int]) -> Box | None:
        """`pixel_box` of `geoms` posed at `xpos`, `xmat` (geom_xpos, geom_xmat)."""
        if len(geoms) == 0:
            return 0, rows[0], 0, rows[0]
        projected = self._corners_in_pixels(geoms, xpos, xmat, width, height)
        if projected is None:
            return None
        u, v = projected
        left, right = max(0, int(np.floor(u.min())) - 2), min(width, int(np.ceil(u.max())) + 2)
        top = max(rows[0], int(np.floor(v.min())) - 2)
        bottom = min(rows[1], int(np.ceil(v.max())) + 2)
        if left >= right or top >= bottom:  # out of the view: nothing to draw
            return 0, rows[0], 0, rows[0]
        return left, top, right, bottom

    def _pixels(self, width: int, height: int, box: Box) -> np.ndarray:
        """RGB rows (top down) of pixel box (left, top, right, bottom) of a width x height
        frame, rendered through that slice of the camera's frustum."""
        left, top, right, bottom = box
        mujoco.mjv_updateScene(self.model, self.data, self.option, self.perturb, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self.vscene)
        self.vscene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = SHADOWS  # 2x faster on llvmpipe
        self.vscene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = REFLECTIONS
        if (top, bottom) != (0, height) or (left, right) != (0, width):
            for eye in self.vscene.camera:  # the frustum's slice through the box
                upper, span = eye.frustum_top, eye.frustum_top - eye.frustum_bottom
                # the whole frame's half width (0: MuJoCo takes it from the viewport's shape)
                eye.frustum_width = half = eye.frustum_width or 0.5 * width / height * span
                eye.frustum_top = upper - span * top / height
                eye.frustum_bottom = upper - span * bottom / height
                if (left, right) != (0, width):
                    start = eye.frustum_center - half
                    a, b = start + 2 * half * left / width, start + 2 * half * right / width
                    eye.frustum_center, eye.frustum_width = (a + b) / 2, (b - a) / 2
        gl_context().make_current()
        # Several scenes share this GL context: bind this scene's framebuffer every time.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        rect = mujoco.MjrRect(0, 0, right - left, bottom - top)
        mujoco.mjr_render(rect, self.vscene, self.context)
        rgb = np.empty((bottom - top, right - left, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, self.context)
        return np.ascontiguousarray(rgb[::-1])  # GL rows start at the bottom

    def _frame(self, rgb: np.ndarray, positions: dict[str, Position], top: int,
               height: int) -> Frame:
        cam = self.camera.fixedcamid
        return Frame(
            rgb=rgb,
            positions=positions,
            looks=self.looks,
            anchors={name: self.data.site_xpos[k].copy() for name, k in self.label_sites.items()},
            camera_pos=self.data.cam_xpos[cam].copy(),
            camera_mat=self.data.cam_xmat[cam].reshape(3, 3).copy(),
            fovy=float(self.model.cam_fovy[cam]),
            top=top,
            height=height,
        )


def boxes_suffice(model: mujoco.MjModel, option: mujoco.MjvOption) -> bool:
    """Whether a pose's pixels can differ from the empty scene's only inside the boxes of the
    geoms posed otherwise (then stills and clip frames render just those boxes)."""
    return not box_leaks(model, option)


def box_leaks(model: mujoco.MjModel, option: mujoco.MjvOption) -> list[str]:
    """What in this scene draws a moving body's pixels outside its geoms' boxes, or changes
    pixels elsewhere when it moves (a lab's plugin scene may have any of these)."""
    m = model
    moving = (m.body_weldid != 0) | (m.body_mocapid >= 0)  # per body: an arm link or an item
    leaks = []
    if SHADOWS and m.vis.quality.shadowsize > 0 and m.light_castshadow.any():
        leaks.append("a shadow-casting light")
    if REFLECTIONS and (m.mat_reflectance > 0).any():
        leaks.append("a reflective material")
    targets = m.light_targetbodyid[m.light_targetbodyid >= 0]
    if moving[m.light_bodyid].any() or moving[targets].any():
        leaks.append("a light on or aimed at a moving body")
    seen = np.asarray(option.sitegroup)[np.clip(m.site_group, 0, 5)] != 0
    if (seen & (m.site_rgba[:, 3] > 0) & moving[m.site_bodyid]).any():
        leaks.append("a visible site on a moving body")
    if m.ntendon or m.nskin or m.nflex:
        leaks.append("tendons, skins or flexes")
    return leaks


def merged_boxes(boxes: Sequence[Box], pass_pixels: int) -> list[Box]:
    """`boxes` with any two merged into the box around both while that covers fewer than
    `pass_pixels` pixels more than the two do (one render pass then costs less than two):
    a sweep from the left, then the pair costing least first. The same boxes in any order
    give the same result."""
    out: list[Box] = []
    for box in sorted(boxes):
        if out and _extra_pixels(out[-1], box) < pass_pixels:
            out[-1] = _around(out[-1], box)
        else:
            out.append(box)
    while len(out) > 1:
        cost, i, j = min((_extra_pixels(a, b), i, j) for i, a in enumerate(out)
                         for j, b in enumerate(out) if i < j)
        if cost >= pass_pixels:
            break
        out[i] = _around(out[i], out[j])
        del out[j]
    return out


def _around(a: Box, b: Box) -> Box:
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


def _extra_pixels(a: Box, b: Box) -> int:
    """Pixels the box around `a` and `b` covers beyond theirs."""
    x0, y0, x1, y1 = _around(a, b)
    return (x1 - x0) * (y1 - y0) - (a[2] - a[0]) * (a[3] - a[1]) - (b[2] - b[0]) * (b[3] - b[1])


def gl_context() -> mujoco.GLContext:
    """This thread's GL context, made on first use; logs the GL renderer once per process."""
    context = getattr(_local, "gl", None)
    if context is None:
        context = mujoco.GLContext(MAX_WIDTH, MAX_HEIGHT)
        context.make_current()
        _local.gl = context
        _log_gl_renderer()
        if threading.current_thread() is threading.main_thread():
            atexit.register(close_thread)  # before PyOpenGL is torn down at exit
    return context


def close_thread() -> None:
    """Free this thread's scenes and GL context (idempotent; the next render makes new ones)."""
    context = getattr(_local, "gl", None)
    renderers = getattr(_local, "renderers", {})
    _local.gl, _local.renderers = None, {}
    if context is None:
        return
    try:
        context.make_current()
        for renderer in renderers.values():
            renderer.context.free()
        context.free()
    except Exception:  # at exit the EGL display may already be terminated
        if hasattr(context, "_context"):
            context._context = None  # nothing left to free: keep GLContext.__del__ from retrying


def _log_gl_renderer() -> None:
    """Log GL_RENDERER so a silent fall back to software rendering on a GPU host is visible."""
    with _logged:
        if _gl_info:
            return

        _gl_info["backend"] = select_backend()
        _gl_info["renderer"] = GL.glGetString(GL.GL_RENDERER).decode(errors="replace")
        _gl_info["version"] = GL.glGetString(GL.GL_VERSION).decode(errors="replace")
        log.info("MuJoCo rendering: MUJOCO_GL=%s GL_RENDERER=%s GL_VERSION=%s",
                 _gl_info["backend"], _gl_info["renderer"], _gl_info["version"])


def gl_info() -> dict[str, str]:
    """Backend, GL_RENDERER and GL_VERSION of this process (empty before the first render)."""
    return dict(_gl_info)


def scene_renderer(domain: str) -> SceneRenderer:
    """This thread's renderer for `domain`, compiled on first use."""
    renderers = getattr(_local, "renderers", None)
    if renderers is None:
        renderers = _local.renderers = {}
    if domain not in renderers:
        gl_context()
        renderers[domain] = SceneRenderer(domain)
    return renderers[domain]


def render_frame(domain: str, state: State, width: int, height: int,
                 rows: tuple[int, int] | None = None) -> Frame:
    """Render `state` of `domain` (only `rows` of the frame, when given) in this thread's
    context."""
    return scene_renderer(domain).render(state, width, height, rows)


_queue_lock = threading.Lock()
_render_queue: tuple[int, queue.SimpleQueue] | None = None  # (pid, jobs) of the render thread


def _serve(jobs: queue.SimpleQueue) -> None:
    """The render thread: run jobs one at a time in this thread's GL context."""
    while True:
        job, future = jobs.get()
        if future.set_running_or_notify_cancel():
            try:
                future.set_result(job())
            except BaseException as error:  # handed to the caller, who re-raises it
                future.set_exception(error)


def submit_to_render_thread(job: Callable[[], T]) -> Future[T]:
    """Queue `job` for this process's one render thread (made on first use, again after fork).

    Mesa serialises GL contexts within a process, so more rendering threads would only add
    contexts (and memory), never speed: every in-process render goes through this one thread.
    """
    global _render_queue
    with _queue_lock:
        if _render_queue is None or _render_queue[0] != os.getpid():
            jobs: queue.SimpleQueue = queue.SimpleQueue()
            threading.Thread(target=_serve, args=(jobs,), name="render", daemon=True).start()
            _render_queue = (os.getpid(), jobs)
        jobs = _render_queue[1]
    future: Future[T] = Future()
    jobs.put((job, future))
    return future


def in_render_thread(job: Callable[[], T]) -> T:
    """Run `job` in the render thread and wait for its result (or its exception)."""
    return submit_to_render_thread(job).result()
