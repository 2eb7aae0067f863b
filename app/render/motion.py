"""How a joint step moves: hand paths per agent (geometry), item paths, and joint angles by IK.

A step is known from the stored data alone: the state before, the state after, both action keys and
whether the robot was blocked. Each agent's move follows from where its items went: an item that
entered the agent's hand was picked (reach, descend, grasp, lift, return), one that left it was
put down (carry, descend, release, lift, return); WAIT idles; a blocked robot reaches towards its
target, stops short while the human acts, and withdraws. Items the layout shifts because another
item left (workspace slots, block regions) settle after the pickers have lifted, and an agent
putting into such a place waits for them. Joint angles come from damped least squares on
MuJoCo's site Jacobian (`mj_jacSite`); nothing here needs a GL context (docs/rendering.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from app.domains import rig
from app.domains.base import AGENTS, Agent, State
from app.domains.common_scene import HAND_DROP, Look, Position, anchors
from app.domains.recipe import kind_of

FPS = 12
LEAD = 0.1  # s still at the start (the Before picture)
APPROACH = 0.5  # rest -> above the source or target
DESCEND = 0.2
GRIP = 0.12  # fingers close or open
LIFT = 0.2
RETURN = 0.45  # above -> rest
SETTLE = 0.28  # items the layout shifts close the gap
TAIL = 0.25  # s still at the end (the After picture, with its tags)
MIN_SECONDS, MAX_SECONDS = 1.5, 2.5
IDLE_LIFT = 0.03  # m a waiting hand rises and settles again: it waits, it is not frozen
CLEARANCE = 0.03  # m between a carried item and the tallest item it passes over
HOVER = 0.15  # a blocked robot stops this far above its target ...
HOVER_BACK = 0.08  # ... and this far back towards its base
STAGE = 0.2  # m aside (towards its rest) where an agent waits for the other to finish
MOVE_OVER = 0.2  # s from there to above the target
CLEAR = 0.15  # s after the other agent's lift: its hand has moved away
FINGER_INNER = rig.FINGER_INNER  # finger inner face at slide 0
FINGER_GAP = 0.001  # closed: this far outside the item
FINGER_PRESHAPE = 0.006  # approaching: this far outside the item
TILT_MAX, TILT_RANGE = 0.35, 0.25  # the human's arm rises up to 0.35 rad as the hand goes down
# the state locations of the hands unless a domain's rules declare their own (base.hands_of);
# the rig's hold sites (rig.HOLD_SITES) are named after the agents, whatever the domain calls them
HANDS: dict[Agent, str] = dict(rig.HANDS)  # type: ignore[arg-type]
POSITION_JOINTS: dict[Agent, tuple[str, ...]] = dict(rig.POSITION_JOINTS)  # type: ignore[arg-type]


def smooth(tau: float) -> float:
    """Minimum-jerk profile 10τ³ − 15τ⁴ + 6τ⁵: zero velocity and acceleration at both ends."""
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau * tau)


@dataclass(frozen=True)
class Segment:
    """The hand's hold point and finger slide going from (p0, s0) at t0 to (p1, s1) at t1."""

    t0: float
    t1: float
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    s0: float = 0.0
    s1: float = 0.0

    def at(self, t: float) -> tuple[np.ndarray, float]:
        """(hold point, finger slide) at time t (clamped to the segment)."""
        k = smooth((t - self.t0) / (self.t1 - self.t0)) if self.t1 > self.t0 else 1.0
        p = np.asarray(self.p0) + k * (np.asarray(self.p1) - np.asarray(self.p0))
        return p, self.s0 + k * (self.s1 - self.s0)


@dataclass
class HandPath:
    """One agent's move: hold-point segments, the item it carries and when, the finger angle."""

    agent: Agent
    kind: str  # pick, put, feint, wait
    rest: tuple[float, float, float]
    segments: list[Segment] = field(default_factory=list)
    item: str | None = None  # the item it carries at some point
    carried: tuple[float, float] = (0.0, -1.0)  # [from, to] times the item hangs in the hand
    angle: float = 0.0  # world angle of the finger axis while grasping / releasing
    source: str = ""  # location it picks from (pick) ...
    target: str = ""  # ... or puts into (put)
    lift_end: float = 0.0
    descend: int = 1  # index of the descent segment (after the approach)

    @property
    def end(self) -> float:
        return self.segments[-1].t1 if self.segments else 0.0

    def at(self, t: float) -> tuple[np.ndarray, float]:
        """Hold point and finger slide at time t (rest before the first segment)."""
        for seg in self.segments:
            if t <= seg.t1:
                return seg.at(t) if t >= seg.t0 else seg.at(seg.t0)
        if self.segments:
            return self.segments[-1].at(self.segments[-1].t1)
        return np.asarray(self.rest), 0.0

    def carries(self, t: float) -> bool:
        return self.item is not None and self.carried[0] <= t <= self.carried[1]


@dataclass(frozen=True)
class ItemPath:
    """An item the layout shifts: straight slide in its row, or a hop over its neighbours."""

    item: str
    p0: Position
    p1: Position
    t0: float
    hop_z: float | None  # None: slide

    def at(self, t: float) -> np.ndarray:
        a, b = np.asarray(self.p0), np.asarray(self.p1)
        third = SETTLE / 3
        if self.hop_z is None:
            return a + smooth((t - self.t0 - third) / third) * (b - a)
        up = np.array([a[0], a[1], self.hop_z])
        over = np.array([b[0], b[1], self.hop_z])
        if t < self.t0 + third:
            return a + smooth((t - self.t0) / third) * (up - a)
        if t < self.t0 + 2 * third:
            return up + smooth((t - self.t0 - third) / third) * (over - up)
        return over + smooth((t - self.t0 - 2 * third) / third) * (b - over)


@dataclass
class StepPlan:
    """Everything that moves in one step, as functions of time in [0, duration]."""

    hands: dict[Agent, HandPath]
    settling: list[ItemPath]
    before: dict[str, Position]
    after: dict[str, Position]
    looks: Mapping[str, Look]
    duration: float

    def times(self, fps: int = FPS) -> list[float]:
        """Frame times: 0, 1/fps, ... up to the duration (rounded up to whole frames)."""
        count = math.ceil(self.duration * fps - 1e-9) + 1
        return [k / fps for k in range(count)]

    def positions(self, t: float, holds: Mapping[Agent, np.ndarray]) -> dict[str, Position]:
        """Where every item is at t, given the hands' hold points at t."""
        placed = dict(self.before)
        for path in self.settling:
            if t >= path.t0 + SETTLE:
                placed[path.item] = path.p1
            elif t > path.t0:
                placed[path.item] = tuple(float(v) for v in path.at(t))
        for hand in self.hands.values():
            if hand.item is None:
                continue
            if hand.carries(t):
                hold = holds[hand.agent]
                drop = HAND_DROP + self.looks[hand.item].size[2]
                placed[hand.item] = (float(hold[0]), float(hold[1]), float(hold[2] - drop))
            elif t > hand.carried[1]:
                placed[hand.item] = self.after[hand.item]
        return placed


def hold_over(p: Position, look: Look) -> tuple[float, float, float]:
    """The hand's hold point when it holds an item resting at `p` (the inverse of `held`)."""
    return (p[0], p[1], p[2] + HAND_DROP + look.size[2])


def _moved(before: State, after: State, hand: str) -> tuple[str | None, str | None]:
    """(item that entered `hand`, item that left it) between the two states."""
    b, a = set(before.items(hand)), set(after.items(hand))
    entered = sorted(a - b)
    left = sorted(b - a)
    return (entered[0] if entered else None), (left[0] if left else None)


def _tops(positions: Mapping[str, Position], looks: Mapping[str, Look]) -> float:
    return max((p[2] + looks[i].size[2] for i, p in positions.items()), default=0.0)


def finger_angle(p: Position, item: str, positions: Mapping[str, Position],
                 looks: Mapping[str, Look]) -> float:
    """World angle of the finger axis (0: along y, π/2: along x) that keeps the fingers clear.

    The fingers close on the item's sides; the axis with more room to the neighbours wins.
    """
    look = looks[item]
    best, room_best = 0.0, -1.0
    for angle, axis in ((0.0, 1), (math.pi / 2, 0)):
        reach = look.size[axis] + FINGER_PRESHAPE + 0.012  # outer face of the finger
        room = math.inf
        for other, q in positions.items():
            if other == item or abs(q[2] - p[2]) > 0.08:
                continue
            gap_axis = abs(q[axis] - p[axis]) - looks[other].size[axis] - reach
            gap_cross = abs(q[1 - axis] - p[1 - axis]) - looks[other].size[1 - axis] - 0.008
            room = min(room, max(gap_axis, gap_cross))
        if room > room_best + 1e-9:
            best, room_best = angle, room
    return best


def slide_for(look: Look | None, angle: float, gap: float) -> float:
    """Finger slide that leaves `gap` between each finger and the item's side (0: wide open)."""
    if look is None:
        return 0.0
    half = look.size[1] if abs(angle) < 1e-9 else look.size[0]
    return max(0.0, FINGER_INNER - half - gap)


def rest_slide(state: State, looks: Mapping[str, Look], hand: str = HANDS["robot"]) -> float:
    """Robot finger slide at rest: closed on the held item, else open (stills and clips agree).

    `hand` is the robot's hand location in the domain's states (`hands_of(rules)["robot"]`).
    """
    held = state.items(hand)
    return slide_for(looks[held[0]], 0.0, FINGER_GAP) if held else 0.0


def plan_step(scene: ModuleType, looks: Mapping[str, Look], before: State, after: State,
              robot_action: str, human_action: str, blocked: bool,
              hand_locations: Mapping[Agent, str] | None = None) -> StepPlan:
    """The motion of one joint step of `scene`'s domain (both agents at once).

    `hand_locations`: which state location is whose hand (`hands_of(rules)`; default HANDS).
    """
    at = dict(hand_locations or HANDS)
    places = anchors(scene.XML)
    pos_before, pos_after = scene.layout(before), scene.layout(after)
    tallest = max(2 * look.size[2] for look in looks.values())
    floor = _tops({**pos_before, **pos_after}, looks) + CLEARANCE
    both = all(before.items(h) != after.items(h) for h in at.values())
    hands: dict[Agent, HandPath] = {}
    for agent in AGENTS:
        # when both move items, the robot travels one layer (item and hand) above the human
        layer = tallest + HAND_DROP + CLEARANCE if both and agent == "robot" else 0.0
        rest = places[rig.HOLD_SITES[agent]]
        travel_z = max(floor, rest[2] - HAND_DROP) + layer
        entered, left = _moved(before, after, at[agent])
        if entered is not None:
            hands[agent] = _pick(agent, rest, entered, before.where(entered), pos_before,
                                 looks, travel_z)
        elif left is not None:
            hands[agent] = _put(agent, rest, left, after.where(left), pos_after, looks,
                                travel_z)
        elif agent == "robot" and blocked:
            hands[agent] = _feint(scene, rest, robot_action, before, after, pos_before, looks,
                                  travel_z, at)
        else:
            hands[agent] = _idle(agent, rest, rest_slide(before, looks, at["robot"])
                                 if agent == "robot" else 0.0)
    _take_turns(hands)
    settling = _settling(before, after, pos_before, pos_after, hands, looks)
    _wait_for_place(hands, settling, before)
    moving = max([h.end for h in hands.values()] + [s.t0 + SETTLE for s in settling] + [LEAD])
    tail = min(max(MAX_SECONDS - moving, 1 / FPS), TAIL)
    return StepPlan(hands, settling, pos_before, pos_after, looks,
                    max(moving + tail, MIN_SECONDS))


def _over(p: Sequence[float], z: float) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(z))


def _idle(agent: Agent, rest: Position, slide: float) -> HandPath:
    """WAIT: the hand rises a little and settles back at rest."""
    up = (rest[0], rest[1], rest[2] + IDLE_LIFT)
    half = (MIN_SECONDS - LEAD - TAIL) / 2
    return HandPath(agent, "wait", rest, [Segment(LEAD, LEAD + half, rest, up, slide, slide),
                                          Segment(LEAD + half, LEAD + 2 * half, up, rest, slide,
                                                  slide)])


def _visit(rest: Position, point: tuple[float, float, float], high: float,
           slides: tuple[float, float, float, float]) -> tuple[list[Segment], float, float]:
    """Rest -> above `point` -> down -> fingers close or open -> up -> rest: (segments, time the
    fingers are done, time the lift ends). `slides` = finger slide above the point, after the
    fingers moved, at the start, back at rest; picks and puts differ only in those."""
    s_above, s_done, s_rest = slides[0], slides[1], slides[3]
    above = _over(point, high)
    t0 = LEAD
    t1 = t0 + APPROACH
    t2 = t1 + DESCEND
    t3 = t2 + GRIP
    t4 = t3 + LIFT
    segs = [Segment(t0, t1, rest, above, slides[2], s_above),
            Segment(t1, t2, above, point, s_above, s_above),
            Segment(t2, t3, point, point, s_above, s_done),
            Segment(t3, t4, point, above, s_done, s_done),
            Segment(t4, t4 + RETURN, above, rest, s_done, s_rest)]
    return segs, t3, t4


def _pick(agent: Agent, rest: Position, item: str, source: str,
          pos_before: Mapping[str, Position], looks: Mapping[str, Look],
          travel_z: float) -> HandPath:
    """Reach above the item, descend, grasp, lift, bring it back to the rest pose."""
    look = looks[item]
    angle = finger_angle(pos_before[item], item, pos_before, looks)
    slides = (slide_for(look, angle, FINGER_PRESHAPE), slide_for(look, angle, FINGER_GAP), 0.0,
              slide_for(look, 0.0, FINGER_GAP))  # open, closed, (empty at rest), closed at rest
    segs, grabbed, lifted = _visit(rest, hold_over(pos_before[item], look),
                                   travel_z + HAND_DROP + 2 * look.size[2], slides)
    path = HandPath(agent, "pick", rest, segs, item, (grabbed, math.inf), angle, source=source)
    path.lift_end = lifted
    return path


def _put(agent: Agent, rest: Position, item: str, target: str,
         pos_after: Mapping[str, Position], looks: Mapping[str, Look],
         travel_z: float) -> HandPath:
    """Carry the held item above its place, descend, release, lift, return empty-handed."""
    look = looks[item]
    angle = finger_angle(pos_after[item], item, pos_after, looks)
    slides = (slide_for(look, angle, FINGER_GAP), slide_for(look, angle, FINGER_PRESHAPE),
              slide_for(look, 0.0, FINGER_GAP), 0.0)  # closed, opened, (closed at rest), empty
    segs, opened, lifted = _visit(rest, hold_over(pos_after[item], look),
                                  travel_z + HAND_DROP + 2 * look.size[2], slides)
    path = HandPath(agent, "put", rest, segs, item, (-math.inf, opened - GRIP), angle,
                    target=target)
    path.lift_end = lifted
    return path


def _feint(scene: ModuleType, rest: Position, robot_action: str, before: State, after: State,
           pos_before: Mapping[str, Position], looks: Mapping[str, Look],
           travel_z: float, at: Mapping[Agent, str]) -> HandPath:
    """The blocked robot: towards its target, stop short above it, withdraw (as it began)."""
    aim, look = _feint_target(scene, robot_action, before, after, pos_before, looks, at)
    held = before.items(at["robot"])
    carried = held[0] if held else None
    carried_look = looks[carried] if carried else None
    back = np.asarray(rest[:2]) - np.asarray(aim[:2])  # towards the robot's own side
    back = back / (np.linalg.norm(back) or 1.0) * HOVER_BACK
    target = hold_over(aim, look)
    extra = 2 * carried_look.size[2] if carried_look else 0.0
    high = max(target[2] + HOVER, travel_z + HAND_DROP + extra)
    hover = (target[0] + back[0], target[1] + back[1], high)
    slide = rest_slide(before, looks, at["robot"])
    t0, t1 = LEAD, LEAD + APPROACH + DESCEND  # arrives while the human grasps
    t2 = t1 + GRIP + 0.1
    segs = [Segment(t0, t1, rest, hover, slide, slide if carried else 0.02),
            Segment(t1, t2, hover, hover, slide if carried else 0.02, slide if carried else 0.02),
            Segment(t2, t2 + RETURN + 0.1, hover, rest, slide if carried else 0.02, slide)]
    carry = (-math.inf, math.inf) if carried else (0.0, -1.0)
    return HandPath("robot", "feint", rest, segs, carried, carry, 0.0)


def _feint_target(scene: ModuleType, robot_action: str, before: State, after: State,
                  pos_before: Mapping[str, Position],
                  looks: Mapping[str, Look], at: Mapping[Agent, str]) -> tuple[Position, Look]:
    """Where the blocked robot aimed: the item it wanted, or the place it wanted to put into."""
    parts = robot_action.split()
    if len(parts) != 3:
        raise ValueError(f"blocked robot action {robot_action!r}: expected 'VERB item place'")
    verb, name, place = parts
    if verb == "PICK":
        taken, _ = _moved(before, after, at["human"])
        if taken is not None and (taken == name or kind_of(taken) == name):
            return pos_before[taken], looks[taken]
        candidates = [i for i in before.items(place) if i == name or kind_of(i) == name]
        item = candidates[0] if candidates else next(iter(pos_before))
        return pos_before[item], looks[item]
    held = before.items(at["robot"])
    if not held:
        raise ValueError(f"blocked {robot_action!r} with an empty robot hand")
    wanted = scene.layout(before.move(held[0], place))[held[0]]
    return wanted, looks[held[0]]


def _settling(before: State, after: State, pos_before: Mapping[str, Position],
              pos_after: Mapping[str, Position], hands: Mapping[Agent, HandPath],
              looks: Mapping[str, Look]) -> list[ItemPath]:
    """Items whose drawn place changes although no agent moved them (a gap closes)."""
    moved = {h.item for h in hands.values() if h.item}
    shifted = [i for i in pos_before if i in pos_after and i not in moved
               and np.linalg.norm(np.subtract(pos_before[i], pos_after[i])) > 1e-9]
    if not shifted:
        return []
    start = max([h.lift_end for h in hands.values() if h.kind == "pick"] + [LEAD])
    paths = []
    hops = 0
    for item in shifted:
        p0, p1 = pos_before[item], pos_after[item]
        if abs(p0[1] - p1[1]) < 1e-9 and abs(p0[2] - p1[2]) < 1e-9:
            paths.append(ItemPath(item, p0, p1, start, None))
            continue
        place = before.where(item)
        tallest = _tops({i: pos_before[i] for i in before.items(place)}, looks)
        hop_z = tallest + 0.01 + looks[item].size[2] + hops * (2 * looks[item].size[2] + 0.01)
        hops += 1
        paths.append(ItemPath(item, p0, p1, start, hop_z))
    return paths


def _take_turns(hands: Mapping[Agent, HandPath]) -> None:
    """Both agents working in one place go one after the other, the second waiting aside.

    A picker goes before a putter (the put may need the picked item's slot); otherwise the
    human goes first (the robot defers, as it does on a collision).
    """
    robot, human = hands["robot"], hands["human"]
    places = {h.agent: h.source or h.target for h in (robot, human)
              if h.kind in ("pick", "put")}
    if len(places) < 2 or places["robot"] != places["human"]:
        return
    first, second = (robot, human) if robot.kind == "pick" and human.kind == "put" else (
        human, robot)
    _delay_descent(second, first.lift_end + CLEAR)


def _wait_for_place(hands: Mapping[Agent, HandPath], settling: list[ItemPath],
                    before: State) -> None:
    """An agent putting into a place waits aside until the items shifting there have settled."""
    for hand in hands.values():
        ready = [s.t0 + SETTLE for s in settling if before.where(s.item) == hand.target]
        if hand.kind == "put" and ready:
            _delay_descent(hand, max(ready) - MOVE_OVER)


def _delay_descent(hand: HandPath, clear: float) -> None:
    """Wait aside (towards the agent's rest) until the place is clear at `clear`, then move over
    and descend. The hand's return is up to 0.15 s quicker to keep the clip short."""
    k = hand.descend
    until = clear + MOVE_OVER
    delay = until - hand.segments[k].t0
    if delay <= 0:
        return
    approach = hand.segments[k - 1]
    above = np.asarray(approach.p1)
    away = np.asarray(hand.rest) - above
    away[2] = 0.0
    aside = above + away / (np.linalg.norm(away) or 1.0) * min(STAGE, np.linalg.norm(away))
    over_from = max(approach.t1, until - MOVE_OVER)
    waits = [Segment(approach.t0, approach.t1, approach.p0, tuple(aside), approach.s0,
                     approach.s1),
             Segment(approach.t1, over_from, tuple(aside), tuple(aside), approach.s1,
                     approach.s1),
             Segment(over_from, until, tuple(aside), approach.p1, approach.s1, approach.s1)]
    shifted = [Segment(s.t0 + delay, s.t1 + delay, s.p0, s.p1, s.s0, s.s1)
               for s in hand.segments[k:]]
    shifted[-1] = _shorter(shifted[-1], min(0.15, delay))
    hand.segments = [*hand.segments[:k - 1], *waits, *shifted]
    hand.descend = k + 2
    hand.carried = (hand.carried[0] + (delay if hand.kind == "pick" else 0.0),
                    hand.carried[1] + delay)
    hand.lift_end += delay


def _shorter(seg: Segment, by: float) -> Segment:
    return Segment(seg.t0, seg.t1 - by, seg.p0, seg.p1, seg.s0, seg.s1)


class ArmIK:
    """Joint angles of both arms for given hold points, by damped least squares on mj_jacSite."""

    DAMPING = 1e-3
    TOLERANCE = 1e-6
    ITERATIONS = 100

    def __init__(self, model) -> None:
        # deferred: loads OpenGL, mujoco
        import mujoco

        self.mujoco = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = {a: model.site(rig.HOLD_SITES[a]).id for a in AGENTS}
        self.dofs = {a: [int(model.jnt_dofadr[model.joint(j).id]) for j in POSITION_JOINTS[a]]
                     for a in AGENTS}
        self.qadr = {a: [int(model.jnt_qposadr[model.joint(j).id]) for j in POSITION_JOINTS[a]]
                     for a in AGENTS}
        joints = {"robot_yaw": POSITION_JOINTS["robot"][0],
                  "robot_elbow": POSITION_JOINTS["robot"][1],
                  "robot_roll": rig.JOINTS["robot_roll"],
                  "robot_finger_l": rig.JOINTS["finger_l"],
                  "robot_finger_r": rig.JOINTS["finger_r"],
                  "human_tilt": rig.JOINTS["human_tilt"],
                  "human_level": rig.JOINTS["human_level"]}
        self.adr = {key: int(model.jnt_qposadr[model.joint(name).id])
                    for key, name in joints.items()}
        mujoco.mj_kinematics(model, self.data)
        self.rest = {a: self.data.site_xpos[self.site[a]].copy() for a in AGENTS}

    def rest_qpos(self, robot_slide: float) -> np.ndarray:
        """Both arms at rest (qpos 0), the robot's fingers at `robot_slide`."""
        q = np.zeros(self.model.nq)
        q[self.adr["robot_finger_l"]] = q[self.adr["robot_finger_r"]] = robot_slide
        return q

    def solve(self, q: np.ndarray, targets: Mapping[Agent, np.ndarray]) -> np.ndarray:
        """`q` updated so each agent's hold site reaches its target (warm-started from `q`)."""
        m, d, mj = self.model, self.data, self.mujoco
        q = q.copy()
        jac = np.zeros((3, m.nv))
        for agent, target in targets.items():
            if np.linalg.norm(np.asarray(target) - self.rest[agent]) < 1e-9:
                q[self.qadr[agent]] = 0.0  # exactly the rest pose: stills and clips agree
                continue
            for _ in range(self.ITERATIONS):
                d.qpos[:] = q
                mj.mj_kinematics(m, d)
                mj.mj_comPos(m, d)
                error = np.asarray(target) - d.site_xpos[self.site[agent]]
                if np.linalg.norm(error) < self.TOLERANCE:
                    break
                mj.mj_jacSite(m, d, jac, None, self.site[agent])
                j = jac[:, self.dofs[agent]]
                # damped least squares: dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e
                step = j.T @ np.linalg.solve(j @ j.T + self.DAMPING**2 * np.eye(3), error)
                q[self.qadr[agent]] += step
            else:
                raise ValueError(f"{agent} hand cannot reach {np.round(target, 3).tolist()} "
                                 f"(off by {np.linalg.norm(error):.4f} m)")
        return q

    def pose(self, q: np.ndarray, plan: StepPlan, t: float) -> tuple[np.ndarray,
                                                                     dict[Agent, np.ndarray]]:
        """(qpos, hold points) of both arms at time t of `plan`."""
        holds, slides = {}, {}
        for agent, hand in plan.hands.items():
            holds[agent], slides[agent] = hand.at(t)
        q = self.solve(q, holds)
        robot = plan.hands["robot"]
        q[self.adr["robot_finger_l"]] = q[self.adr["robot_finger_r"]] = slides["robot"]
        # the finger axis turns from its rest direction to the grasp direction and back
        turn = _turn(robot, t)
        q[self.adr["robot_roll"]] = turn - q[self.adr["robot_yaw"]] - q[self.adr["robot_elbow"]]
        drop = self.rest["human"][2] - holds["human"][2]
        tilt = TILT_MAX * min(max(drop / TILT_RANGE, 0.0), 1.0)
        q[self.adr["human_tilt"]] = tilt
        q[self.adr["human_level"]] = -tilt
        return q, holds


def _turn(hand: HandPath, t: float) -> float:
    """World finger angle at t: rest direction (0) blending to the grasp angle while down low."""
    if hand.kind not in ("pick", "put") or not hand.segments or hand.angle == 0.0:
        return 0.0
    first, last = hand.segments[0], hand.segments[-1]
    if t <= first.t1:
        return hand.angle * smooth((t - first.t0) / (first.t1 - first.t0))
    if t >= last.t0:
        return hand.angle * (1.0 - smooth((t - last.t0) / (last.t1 - last.t0)))
    return hand.angle
