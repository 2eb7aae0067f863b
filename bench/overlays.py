"""CPU ms of a step's two overlays (the labels of its stills, issue 26): this tree's
`draw_overlays` against another checkout's, on the same GL frames, interleaved step by step in
one process (so other load hits both alike), and whether the pictures are pixel-identical.
Both are warmed up first on other steps (fonts, label plates); `--rounds` above 1 draws the same
steps again, which flatters whatever is kept across pictures (one round is the honest figure).

Usage: .venv/bin/python bench/overlays.py --against /work/main [--steps 60] [--rounds 1]
       [--seed 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.domains import get_domain  # noqa: E402
from app.render import scene_module, view_rows  # noqa: E402
from app.render.overlay import draw_overlays  # noqa: E402
from app.render.renderer import render_frame  # noqa: E402
from app.study.images import marks  # noqa: E402
from bench.render import clip_steps, former_overlay  # noqa: E402

SIZE = (1280, 960)  # the step pages' stills, table view


def frames(count: int, seed: int) -> list[tuple]:
    """(domain, state after, its highlight, its GL frame) of `count` seeded random steps."""
    found = []
    for domain, step in clip_steps(count, seed=seed):
        tags = marks(domain, step.before, {
            "robot_action": step.robot_action, "human_action": step.human_action,
            "robot_blocked": step.robot_blocked, "state_after": step.after})
        state = get_domain(domain).state_from_dict(step.after)
        rows = view_rows(domain, SIZE[1], "table")
        found.append((domain, state, tags, render_frame(domain, state, *SIZE, rows)))
    return found


def main() -> None:
    """Print CPU ms per step of both trees' overlays and whether their pixels are identical."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, metavar="TREE")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    theirs = former_overlay(args.against).draw_overlays
    cpu = {"against": 0.0, "this": 0.0}
    identical = True
    for domain, state, tags, frame in frames(12, args.seed + 1000):  # warm-up, not counted
        for draw in (theirs, draw_overlays):
            draw(frame, scene_module(domain), state, (tags, ()))
    steps = frames(args.steps, args.seed)
    for _ in range(args.rounds):
        for k, (domain, state, tags, frame) in enumerate(steps):
            scene = scene_module(domain)
            pictures = {}
            ways = [("against", theirs), ("this", draw_overlays)]
            for way, draw in ways if k % 2 else ways[::-1]:  # either goes first as often
                start = time.process_time()
                pictures[way] = draw(frame, scene, state, (tags, ()))
                cpu[way] += time.process_time() - start
            identical &= all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in
                             zip(pictures["against"], pictures["this"], strict=True))
    n = args.rounds * len(steps)
    was, now = (1000 * cpu[way] / n for way in ("against", "this"))
    print(f"overlays (2) of {len(steps)} steps x {args.rounds} rounds, CPU ms per step: "
          f"{args.against} {was:.2f}, this tree {now:.2f} ({was / now:.2f}x); pixels "
          f"{'identical' if identical else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
