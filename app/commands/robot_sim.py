"""``implied robot-sim --url URL --token T``: a simulated robot executor (app.lab.robot_sim)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
from pathlib import Path

HELP = "a simulated robot executor for lab mode: plays each command as its motion clip"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Server, token, and how the simulated robot behaves."""
    parser.add_argument("--url", required=True, help="ws://HOST:PORT/lab/ws")
    parser.add_argument("--token", required=True, help="the study's device token")
    parser.add_argument("--failure-rate", type=float, default=0.0, metavar="P")
    parser.add_argument("--latency", type=float, default=0.0, metavar="SECONDS",
                        help="added before each motion starts")
    parser.add_argument("--time-scale", type=float, default=1.0, metavar="X",
                        help="multiplies the clip duration (0.01: a 2 s clip in 20 ms)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the failures")
    parser.add_argument("--journal", type=Path, help="JSON file of the command ids run "
                        "(at most once also across restarts of the sim)")
    parser.add_argument("--render", type=Path, metavar="DIR",
                        help="also render each executed command's MuJoCo motion clip headless "
                        "into DIR/<command id>.mp4 (.webp without H.264); set MUJOCO_GL=egl "
                        "or osmesa where there is no display")
    parser.add_argument("--render-size", default="640x480", metavar="WxH",
                        help="clip size (default 640x480, the pages' clip size)")


def render_size(text: str) -> tuple[int, int]:
    """``WxH`` as (width, height), both positive."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise SystemExit(f"--render-size {text!r}: expected WxH, e.g. 640x480")
    return int(parts[0]), int(parts[1])


def run(args: argparse.Namespace) -> int:
    """Connect and serve until interrupted."""
    # deferred: loads websockets
    from app.lab.robot_sim import RobotSim, SimOptions

    if not 0 <= args.failure_rate <= 1 or args.latency < 0 or args.time_scale < 0:
        raise SystemExit("--failure-rate must be in [0, 1]; --latency and --time-scale >= 0")
    size = render_size(args.render_size)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    sim = RobotSim(args.url, args.token, SimOptions(args.failure_rate, args.latency,
                                                    args.time_scale, args.seed,
                                                    render_dir=args.render,
                                                    render_size=size),
                   journal_path=args.journal)
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(sim.run())
    return 0
