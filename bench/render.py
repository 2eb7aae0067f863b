"""Rendering benchmark: ms per 640x480 frame per domain (first, uncached p50/p90 split into GL
render / overlay / JPEG / PNG encode, cache hit), then frames/s of a 2-process pool vs in-process.

Usage: .venv/bin/python bench/render.py [--frames 20] [--pool 2] [--rounds 3]
Targets (issue 3): <= 60 ms p50 uncached incl. JPEG encode, <= 1 ms cache hit.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import os
import statistics
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from app.domains import DOMAINS, get_domain  # noqa: E402
from app.domains.base import State  # noqa: E402
from app.render import (  # noqa: E402
    CACHE,
    JPEG_QUALITY,
    PNG_COMPRESS_LEVEL,
    encode_frame,
    render_jpeg,
)
from app.render.cache import RenderCache  # noqa: E402

W, H = 640, 480


def distinct_states(domain: str, count: int, seed: int = 0) -> list[State]:
    """`count` different states from seeded random joint steps over the initial states."""
    dom = get_domain(domain)
    rng = np.random.default_rng(seed)
    seen: dict[tuple, State] = {}
    ids = list(dom.initial_state_ids)
    while len(seen) < count:
        state = dom.initial_state(ids[len(seen) % len(ids)])
        for _ in range(int(rng.integers(1, 12))):
            robot = dom.feasible_actions(state, "robot")
            human = dom.feasible_actions(state, "human")
            state = dom.step(state, robot[rng.integers(len(robot))],
                             human[rng.integers(len(human))])
        seen.setdefault(state.locations, state)
    return list(seen.values())


def ms(seconds: list[float], q: float = 50) -> float:
    return 1000 * float(np.percentile(seconds, q))


def per_domain(domain: str, frames: int) -> None:
    from app.render.overlay import draw_overlay
    from app.render.renderer import render_frame, scene_module

    states = distinct_states(domain, frames + 1)
    t = time.perf_counter()
    render_jpeg(domain, states[0], W, H)
    first = time.perf_counter() - t
    gl, overlay, jpeg, png, total = [], [], [], [], []
    for state in states[1:]:
        t0 = time.perf_counter()
        frame = render_frame(domain, state, W, H)
        t1 = time.perf_counter()
        image = draw_overlay(frame, scene_module(domain), state, ())
        t2 = time.perf_counter()
        image.save(io.BytesIO(), "JPEG", quality=JPEG_QUALITY)
        t3 = time.perf_counter()
        image.save(io.BytesIO(), "PNG", compress_level=PNG_COMPRESS_LEVEL)
        t4 = time.perf_counter()
        gl.append(t1 - t0)
        overlay.append(t2 - t1)
        jpeg.append(t3 - t2)
        png.append(t4 - t3)
        total.append(t3 - t0)
    hits = []
    render_jpeg(domain, states[1], W, H)
    for _ in range(200):
        t = time.perf_counter()
        render_jpeg(domain, states[1], W, H)
        hits.append(time.perf_counter() - t)
    print(f"{domain:14s} first {1000 * first:6.0f} ms | uncached+JPEG p50 {ms(total):5.1f} "
          f"p90 {ms(total, 90):5.1f} ms (GL {ms(gl):4.1f}, overlay {ms(overlay):4.1f}, "
          f"JPEG {ms(jpeg):4.1f}, PNG {ms(png):5.1f}) | cache hit p50 "
          f"{1e6 * statistics.median(hits):5.1f} µs")


async def pool_throughput(size: int, jobs: list[tuple[str, dict]]) -> float:
    from app.render.pool import RenderPool

    pool = RenderPool(size=size, cache=RenderCache())
    pool.start()
    try:
        await asyncio.gather(*(pool.render(d, s, W, H, (), "png") for d, s in jobs[:size * 2]))
        pool.cache.clear()
        t = time.perf_counter()
        await asyncio.gather(*(pool.render(d, s, W, H) for d, s in jobs))
        return len(jobs) / (time.perf_counter() - t)
    finally:
        pool.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"{W}x{H}, {args.frames} distinct uncached states per domain, MUJOCO_GL="
          f"{os.environ['MUJOCO_GL']}, {os.cpu_count()} CPUs")
    for domain in DOMAINS:
        per_domain(domain, args.frames)
    from app.render.renderer import gl_info

    print(f"GL_RENDERER: {gl_info().get('renderer')}")
    jobs = [(d, get_domain(d).state_to_dict(s)) for d in DOMAINS
            for s in distinct_states(d, 12, seed=1)]
    inline, pooled = [], []
    for _ in range(args.rounds):  # interleaved: other load on the machine hits both alike
        CACHE.clear()
        t = time.perf_counter()
        for d, s in jobs:
            encode_frame(d, get_domain(d).state_from_dict(s), W, H, (), "jpeg")
        inline.append(len(jobs) / (time.perf_counter() - t))
        pooled.append(asyncio.run(pool_throughput(args.pool, jobs)))
    ratios = [p / i for p, i in zip(pooled, inline, strict=True)]
    print(f"throughput, {len(jobs)} uncached JPEG frames x {args.rounds} rounds (median): "
          f"in-process {statistics.median(inline):5.1f} frames/s, pool of {args.pool} spawned "
          f"workers {statistics.median(pooled):5.1f} frames/s, ratio "
          f"{statistics.median(ratios):.2f}x (per round: {', '.join(f'{r:.2f}' for r in ratios)})")

if __name__ == "__main__":
    main()
