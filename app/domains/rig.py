"""The standard arm rig every scene gets: a SCARA robot arm and the participant's arm and hand.

A scene file says where the rig stands with one element in its ``<worldbody>``::

    <rig robot_base="-0.66 0.42" robot_rest="-0.30 0.20" human_base="0.78 0.3"
         human_rest="0.22 0.16 0.3"/>

and the platform replaces it with the bodies below (`expand`), so no scene copies them and
`app.render.motion` reads the joint and site names from here. ``robot_rest`` / ``human_rest``
are where each hand's hold point is at rest; the robot's two links (0.6 m, 0.56 m) are posed to
reach it. Optional: ``robot_label`` / ``human_label`` (label sites, relative to each base) and
``human_elbow`` (the forearm's start, relative to the hand). Nothing here imports MuJoCo.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

__all__ = ["FINGER_INNER", "HANDS", "HOLD_SITES", "JOINTS", "LABEL_SITES", "POSITION_JOINTS",
           "RIG_VERSION", "expand"]

RIG_VERSION = "1"  # part of every frame and clip cache key (app.render.scene_version)
HANDS = {"robot": "robot_hand", "human": "human_hand"}
HOLD_SITES = {agent: f"{hand}_hold" for agent, hand in HANDS.items()}
LABEL_SITES = {"robot": "label_robot", "human": "label_human"}
POSITION_JOINTS = {
    "robot": ("robot_yaw", "robot_elbow", "robot_lift"),  # SCARA: the hold point moves by these
    "human": ("human_x", "human_y", "human_z"),
}
JOINTS = {  # the other joints motion.py drives
    "robot_roll": "robot_roll", "finger_l": "robot_finger_l", "finger_r": "robot_finger_r",
    "human_tilt": "human_tilt", "human_level": "human_level",
}
LINKS = (0.6, 0.56)  # robot link lengths, m
FINGER_OFFSET, FINGER_HALF = 0.055, 0.006
FINGER_INNER = FINGER_OFFSET - FINGER_HALF  # finger inner face at slide 0
SLEEVE = (1.424, 0.5784, -0.445)  # the sleeve's far end, from the elbow point
_DEFAULTS = {"robot_label": "0.02 0 0.5", "human_label": "-0.1 -0.02 0.4",
             "human_elbow": "0.34 0.06"}

_ROBOT = """\
<body name="robot_arm" pos="{base}">
  <geom name="robot_base" type="cylinder" size="0.07 0.03" pos="0 0 0.03" rgba="0.25 0.27 0.3 1"/>
  <geom name="robot_column" type="cylinder" size="0.045 0.18" pos="0 0 0.24"
    rgba="0.25 0.27 0.3 1"/>
  <site name="label_robot" pos="{label}" size="0.005" group="5"/>
  <body name="robot_link1" pos="0 0 0.42">
    <joint name="robot_yaw" type="hinge" axis="0 0 1"/>
    <geom name="robot_shoulder" type="cylinder" size="0.055 0.03" rgba="0.25 0.27 0.3 1"/>
    <geom name="robot_link1" type="capsule" size="0.035" fromto="0 0 0 {link1} 0"
      rgba="0.92 0.55 0.15 1"/>
    <body name="robot_link2" pos="{link1} 0">
      <joint name="robot_elbow" type="hinge" axis="0 0 1"/>
      <geom name="robot_elbow" type="cylinder" size="0.045 0.028" rgba="0.25 0.27 0.3 1"/>
      <geom name="robot_link2" type="capsule" size="0.03" fromto="0 0 0 {link2} 0"
        rgba="0.92 0.55 0.15 1"/>
      <body name="robot_quill" pos="{link2} 0">
        <joint name="robot_lift" type="slide" axis="0 0 1"/>
        <geom name="robot_quill" type="cylinder" size="0.016 0.13" pos="0 0 0.01"
          rgba="0.55 0.57 0.6 1"/>
        <body name="robot_hand" pos="0 0 -0.12">
          <joint name="robot_roll" type="hinge" axis="0 0 1"/>
          <geom name="robot_wrist" type="cylinder" size="0.025 0.02" pos="0 0 0.02"
            rgba="0.25 0.27 0.3 1"/>
          <geom name="robot_palm" type="box" size="0.03 0.06 0.01" rgba="0.25 0.27 0.3 1"/>
          <site name="robot_hand_hold" pos="0 0 0" size="0.005" group="5"/>
          <body name="robot_finger_l">
            <joint name="robot_finger_l" type="slide" axis="0 -1 0"/>
            <geom name="robot_finger_l" type="box" size="0.008 0.006 0.0375" pos="0 0.055 -0.0475"
              rgba="0.35 0.37 0.4 1"/>
          </body>
          <body name="robot_finger_r">
            <joint name="robot_finger_r" type="slide" axis="0 1 0"/>
            <geom name="robot_finger_r" type="box" size="0.008 0.006 0.0375" pos="0 -0.055 -0.0475"
              rgba="0.35 0.37 0.4 1"/>
          </body>
        </body>
      </body>
    </body>
  </body>
</body>"""

_HUMAN = """\
<body name="human_arm" pos="{base} 0">
  <site name="label_human" pos="{label}" size="0.005" group="5"/>
  <body name="human_reach" pos="{reach}">
    <joint name="human_x" type="slide" axis="1 0 0"/>
    <joint name="human_y" type="slide" axis="0 1 0"/>
    <joint name="human_z" type="slide" axis="0 0 1"/>
    <body name="human_tilt">
      <joint name="human_tilt" type="hinge" axis="0.3764 -0.9265 0"/>
      <geom name="human_sleeve" type="capsule" size="0.045" fromto="{sleeve} {elbow} 0"
        rgba="0.25 0.45 0.75 1"/>
      <geom name="human_forearm" type="capsule" size="0.032" fromto="{elbow} 0 0.08 0.01 0.01"
        rgba="0.94 0.76 0.64 1"/>
      <body name="human_hand" pos="0.02 0 0">
        <joint name="human_level" type="hinge" axis="0.3764 -0.9265 0" pos="-0.02 0 0"/>
        <geom name="human_palm" type="ellipsoid" size="0.05 0.04 0.014" rgba="0.94 0.76 0.64 1"/>
        <geom name="human_finger1" type="capsule" size="0.009"
          fromto="-0.035 0.025 -0.005 -0.055 0.028 -0.03"
          rgba="0.94 0.76 0.64 1"/>
        <geom name="human_finger2" type="capsule" size="0.009"
          fromto="-0.04 0.008 -0.005 -0.062 0.008 -0.03"
          rgba="0.94 0.76 0.64 1"/>
        <geom name="human_finger3" type="capsule" size="0.009"
          fromto="-0.04 -0.01 -0.005 -0.06 -0.013 -0.03"
          rgba="0.94 0.76 0.64 1"/>
        <geom name="human_thumb" type="capsule" size="0.01"
          fromto="0 -0.035 -0.005 -0.03 -0.055 -0.03"
          rgba="0.94 0.76 0.64 1"/>
        <site name="human_hand_hold" pos="-0.02 0 0" size="0.005" group="5"/>
      </body>
    </body>
  </body>
</body>"""


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{round(v, 4):.4g}" if abs(v) >= 1e-9 else "0" for v in values)


def _floats(element: ET.Element, key: str, n: int) -> tuple[float, ...]:
    text = element.get(key, _DEFAULTS.get(key))
    if text is None:
        raise ValueError(f"<rig> needs {key}=\"{' '.join(['x', 'y', 'z'][:n])}\"")
    values = tuple(float(v) for v in text.split())
    if len(values) != n:
        raise ValueError(f"<rig {key}={text!r}>: expected {n} numbers")
    return values


def robot_links(base: Sequence[float], rest: Sequence[float]) -> tuple[tuple[float, float], ...]:
    """The two link vectors (x, y) that put the robot's hold point at `rest` (elbow out)."""
    (l1, l2), tx, ty = LINKS, rest[0] - base[0], rest[1] - base[1]
    c = (tx * tx + ty * ty - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"<rig>: robot_rest {tuple(rest)} is out of the arm's reach from "
                         f"robot_base {tuple(base)} ({l1 + l2:.2f} m at most, "
                         f"{abs(l1 - l2):.2f} m at least)")
    elbow = -math.acos(c)
    angle = math.atan2(ty, tx) - math.atan2(l2 * math.sin(elbow), l1 + l2 * math.cos(elbow))
    first = (l1 * math.cos(angle), l1 * math.sin(angle))
    return first, (tx - first[0], ty - first[1])


def rig_bodies(element: ET.Element) -> list[ET.Element]:
    """The robot and human arm bodies a ``<rig .../>`` element stands for."""
    robot_base = _floats(element, "robot_base", 2)
    link1, link2 = robot_links(robot_base, _floats(element, "robot_rest", 2))
    human_base = _floats(element, "human_base", 2)
    hx, hy, hz = _floats(element, "human_rest", 3)
    elbow = _floats(element, "human_elbow", 2)
    robot = _ROBOT.format(base=_fmt((*robot_base, 0.0)), label=element.get(
        "robot_label", _DEFAULTS["robot_label"]), link1=_fmt(link1), link2=_fmt(link2))
    human = _HUMAN.format(
        base=_fmt(human_base), label=element.get("human_label", _DEFAULTS["human_label"]),
        reach=_fmt((hx - human_base[0], hy - human_base[1], hz)), elbow=_fmt(elbow),
        sleeve=_fmt((elbow[0] + SLEEVE[0], elbow[1] + SLEEVE[1], SLEEVE[2])))
    return [ET.fromstring(robot), ET.fromstring(human)]


def expand(root: ET.Element, source: str = "scene") -> ET.Element:
    """`root` (a parsed scene file) with its ``<rig/>`` replaced by the arm bodies, in place."""
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise ValueError(f"{source} has no <worldbody>")
    if any(e.get("name") in ("robot_arm", "human_arm") for e in root.iter("body")):
        raise ValueError(f"{source} defines the arm bodies itself: replace them with one "
                         "<rig robot_base=... robot_rest=... human_base=... human_rest=.../> "
                         "(the platform inserts the standard rig, app/domains/rig.py)")
    rigs = worldbody.findall("rig")
    if len(rigs) != 1:
        raise ValueError(f"{source}: expected one <rig .../> in <worldbody>, found {len(rigs)} "
                         "(the platform inserts the standard arm rig there)")
    at = list(worldbody).index(rigs[0])
    worldbody.remove(rigs[0])
    for k, body in enumerate(rig_bodies(rigs[0])):
        worldbody.insert(at + k, body)
    return root
