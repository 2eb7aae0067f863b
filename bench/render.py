"""Rendering benchmark: ms per 640x480 frame per domain (first, uncached p50/p90 split into GL
render / overlay / JPEG / PNG encode, cache hit), the step pages' picture (1280x960 table view)
against 640x480, then frames/s of a 2-process pool vs in-process.

``--clips``: motion clips (issue 15): frames/s of one process and the H.264 encoder's share of a
clip, then a live server (uvicorn, render pool) with simulated participants walking Study A over
the JSON API: how long after the action submission commits the step's clip has arrived (the
server prefetches it; the participant asks for it right away, as the feedback page does), and
the p95 of every other request, for each ``--participants`` level (1 is the baseline).

``--stills``: CPU ms of one step's stills as the render worker draws them (issue 26): the state
after rendered once at 1280x960 (table view), its two overlays (the After picture with the
highlight tags, the next action page's untagged one) and two JPEG encodes, by stage; beside it,
in the same process and interleaved step by step (so other load hits both alike), the same
stills drawn the way they were before (the whole view rendered, each overlay laid out from
scratch), and how far the two pictures differ in pixels.

Usage: .venv/bin/python bench/render.py [--frames 20] [--pool 2] [--rounds 3]
       .venv/bin/python bench/render.py --clips [--participants 1 30] [--steps 8]
       .venv/bin/python bench/render.py --stills [--still-steps 40] [--rounds 3] [--against TREE]
(``--against``: the former way's overlays from another checkout, e.g. ``git worktree add
/tmp/main-before <commit>``; without it, this tree's overlay drawn per highlight.)
Targets: <= 60 ms p50 uncached incl. JPEG encode, <= 1 ms cache hit (issue 3); clip ready
<= 1.0 s p95 with one participant, <= 3 s p95 with 30 and other requests' p95 <= 300 ms (15).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import os
import statistics
import sys
import time
import types
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from app.domains import get_domain  # noqa: E402
from app.domains.base import State  # noqa: E402
from app.domains.paper import PAPER_DOMAINS as DOMAINS  # noqa: E402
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


def page_picture_cost(frames: int, rounds: int) -> None:
    """ms per uncached JPEG of the pages' picture (1280x960 frame, table view) vs 640x480 full."""
    from app.web.images import VIEW

    states = [(d, s) for d in DOMAINS for s in distinct_states(d, frames, seed=2)]
    small, large = [], []
    for _ in range(rounds):  # interleaved, so other load on the machine hits both alike
        t = time.perf_counter()
        for d, s in states:
            encode_frame(d, s, W, H, (), "jpeg")
        small.append((time.perf_counter() - t) / len(states))
        t = time.perf_counter()
        for d, s in states:
            encode_frame(d, s, 1280, 960, (), "jpeg", VIEW)
        large.append((time.perf_counter() - t) / len(states))
    ratios = [b / a for a, b in zip(small, large, strict=True)]
    print(f"page picture, {len(states)} states x {rounds} rounds (median): 640x480 full "
          f"{1000 * statistics.median(small):5.1f} ms, 1280x960 {VIEW} view (1280x701) "
          f"{1000 * statistics.median(large):5.1f} ms, ratio {statistics.median(ratios):.2f}x")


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


def clip_steps(count: int, seed: int = 3) -> list[tuple[str, object]]:
    """`count` (domain, ClipStep) pairs from seeded random play, domains taking turns."""
    from app.render.clip import ClipStep

    rng = np.random.default_rng(seed)
    steps = []
    for k in range(count):
        domain = DOMAINS[k % len(DOMAINS)]
        dom = get_domain(domain)
        state = dom.initial_state(dom.initial_state_ids[k % len(dom.initial_state_ids)])
        for _ in range(int(rng.integers(0, 6)) + 1):
            robots, humans = (dom.feasible_actions(state, a) for a in ("robot", "human"))
            robot, human = robots[rng.integers(len(robots))], humans[rng.integers(len(humans))]
            after, blocked = dom.step_outcome(state, robot, human)
            step = ClipStep(dom.state_to_dict(state), dom.state_to_dict(after), robot.key,
                            human.key, blocked)
            state = after
        steps.append((domain, step))
    return steps


def former_overlay(tree: str) -> types.ModuleType:
    """Another tree's app/render/overlay.py with its own placement.py, loaded beside this
    tree's (the former way's labels, in this process)."""
    modules = {}
    for name in ("placement", "overlay"):
        path = Path(tree) / "app" / "render" / f"{name}.py"
        source = path.read_text().replace("from app.render.placement import",
                                          "from _former_placement import")
        module = types.ModuleType(f"_former_{name}")
        module.__file__ = str(path)
        sys.modules[module.__name__] = module
        exec(compile(source, str(path), "exec"), module.__dict__)  # noqa: S102
        modules[name] = module
    return modules["overlay"]


def stills_bench(count: int, rounds: int, against: str | None = None) -> None:
    """CPU ms per step of the stills, by stage, now and drawn the former way (see the doc)."""
    from collections import Counter

    from app.render import _encode, encode_frames, scene_module, view_rows
    from app.render.overlay import draw_overlay
    from app.render.renderer import render_frame, scene_renderer
    from app.study.images import marks

    former = former_overlay(against).draw_overlay if against else draw_overlay

    size = (1280, 960)
    steps = []
    for domain, step in clip_steps(count, seed=5):
        tags = marks(domain, step.before, {
            "robot_action": step.robot_action, "human_action": step.human_action,
            "robot_blocked": step.robot_blocked, "state_after": step.after})
        steps.append((domain, get_domain(domain).state_from_dict(step.after), tags))
    cpu: dict[str, Counter[str]] = {"now": Counter(), "before": Counter()}
    by_domain: dict[str, Counter[str]] = {"now": Counter(), "before": Counter()}
    current = [""]  # the domain being drawn

    def timed(way: str, stage: str, function, *args):  # noqa: ANN001, ANN202
        t = time.process_time()
        result = function(*args)
        cpu[way][stage] += time.process_time() - t
        by_domain[way][current[0]] += time.process_time() - t
        return result

    def now(domain: str, state: State, tags: tuple[str, ...]) -> list:
        rows = view_rows(domain, size[1], "table")
        frame = timed("now", "GL render", render_frame, domain, state, *size, rows)
        try:
            from app.render.overlay import draw_overlays
        except ImportError:  # a tree before the shared layout
            images = [timed("now", "overlays (2)", draw_overlay, frame, scene_module(domain),
                            state, h) for h in (tags, ())]
        else:
            images = timed("now", "overlays (2)", draw_overlays, frame, scene_module(domain),
                           state, (tags, ()))
        for image in images:
            timed("now", "JPEG encoding (2)", _encode, image, "jpeg")
        return images

    def before(domain: str, state: State, tags: tuple[str, ...]) -> list:
        rows = view_rows(domain, size[1], "table")
        renderer = scene_renderer(domain)
        frame = timed("before", "GL render", lambda: renderer.draw(renderer.pose(state), *size,
                                                                   rows))
        images = [timed("before", "overlays (2)", former, frame, scene_module(domain), state,
                        h) for h in (tags, ())]
        for image in images:
            timed("before", "JPEG encoding (2)", _encode, image, "jpeg")
        same.append(all(np.array_equal(np.asarray(a), np.asarray(draw_overlay(
            frame, scene_module(domain), state, h))) for a, h in zip(images, (tags, ()),
                                                                     strict=True)))
        return images

    for domain in DOMAINS:  # GL contexts, scenes, fonts, the empty scenes: not per step
        dom = get_domain(domain)
        encode_frames(domain, dom.initial_state(dom.initial_state_ids[0]), *size, ((), ()),
                      "jpeg", "table")
    differing, worst, mean, pixels, same = [], 0, [], 0, []
    for _ in range(rounds):
        for domain, state, tags in steps:
            current[0] = domain
            ours, theirs = now(domain, state, tags), before(domain, state, tags)
            for a, b in zip(ours, theirs, strict=True):
                diff = np.abs(np.asarray(a, dtype=np.int16) - np.asarray(b, dtype=np.int16))
                differing.append(int((diff.max(axis=2) > 0).sum()))
                pixels = diff.shape[0] * diff.shape[1]
                worst = max(worst, int(diff.max()))
                mean.append(float(diff.mean()))
    n = rounds * len(steps)
    print(f"stills of {len(steps)} steps x {rounds} rounds, {size[0]}x{size[1]} table view, "
          f"CPU ms per step (process time), load average {os.getloadavg()[0]:.1f}; before: "
          f"the whole view rendered, each overlay laid out by {against or 'this tree'}")
    print(f"{'stage':20s} {'before':>8s} {'now':>8s}")
    for stage in cpu["before"]:
        was, now_ms = (1000 * cpu[way][stage] / n for way in ("before", "now"))
        print(f"{stage:20s} {was:8.1f} {now_ms:8.1f}")
    total = {way: 1000 * sum(c.values()) / n for way, c in cpu.items()}
    print(f"{'stills, all':20s} {total['before']:8.1f} {total['now']:8.1f}  "
          f"({total['before'] / total['now']:.2f}x cheaper)")
    for domain in DOMAINS:
        k = rounds * sum(1 for d, _, _ in steps if d == domain)
        was, now_ms = (1000 * by_domain[way][domain] / k for way in ("before", "now"))
        print(f"  {domain:18s} {was:8.1f} {now_ms:8.1f}  ({was / now_ms:.2f}x)")
    print(f"pictures: pixels differing per picture max {max(differing)}, mean "
          f"{statistics.mean(differing):.1f} of {pixels}; max abs difference {worst}, "
          f"mean abs difference {max(mean):.6f} (worst picture); the former overlays drawn on "
          f"the same frame: {'identical' if all(same) else 'DIFFERENT'} to this tree's")


def served_clip_size() -> tuple[int, int]:
    """The size the feedback page's clips render at (the pictures' size before issue 15's
    latency work, `clip_size` of it since)."""
    from app.config import Settings

    settings = Settings()
    size = (settings.render_width, settings.render_height)
    try:
        from app.render.clip import clip_size
    except ImportError:  # an older tree: clips at the pictures' size
        return size
    return clip_size(*size)


def clip_process(count: int, width: int = W, height: int = H, view: str = "full") -> None:
    """Frames/s of clip rendering in one process, and the encoder's share of a clip."""
    from app.render.clip import clip_format, clip_frames, encode_mp4, encode_webp

    fmt = clip_format()
    encode = encode_mp4 if fmt == "mp4" else encode_webp
    steps = clip_steps(count)
    for domain in DOMAINS:  # compile every scene first
        render_jpeg(domain, get_domain(domain).initial_state(get_domain(domain)
                                                             .initial_state_ids[0]), W, H)
    frames = rendered = 0
    render_s, encode_s, sizes, totals, cpu = 0.0, 0.0, [], [], 0.0
    stages: dict[str, float] = {}
    with timed_stages(stages):
        for domain, step in steps:
            c0 = time.process_time()  # CPU seconds (all threads): less at the mercy of other load
            t0 = time.perf_counter()
            images = clip_frames(domain, step, width, height, view=view)
            t1 = time.perf_counter()
            data = encode(images, 12)
            t2 = time.perf_counter()
            cpu += time.process_time() - c0
            frames += len(images)
            rendered += len({id(i) for i in images})
            render_s, encode_s = render_s + t1 - t0, encode_s + t2 - t1
            sizes.append(len(data))
            totals.append(t2 - t0)
    shape = f"{images[0].width}x{images[0].height}"
    print(f"clips in one process, {width}x{height} {view} view ({shape}), {count} random steps, "
          f"{fmt}: {frames / count:.1f} "
          f"frames per clip ({rendered / count:.1f} rendered, the rest repeat a still), "
          f"{rendered / render_s:.1f} rendered frames/s (GL + overlay + IK), "
          f"{frames / (render_s + encode_s):.1f} clip frames/s incl. encoding; clip p50 "
          f"{ms(totals):.0f} ms p95 {ms(totals, 95):.0f} ms, {1000 * cpu / count:.0f} CPU ms per "
          f"clip; the encoder's share "
          f"{100 * encode_s / (render_s + encode_s):.0f} % ({1000 * encode_s / count:.0f} ms per "
          f"clip); {statistics.median(sizes) / 1024:.0f} KiB median")
    print("  CPU ms per clip by stage: " + ", ".join(
        f"{name} {1000 * value / count:.0f}" for name, value in stages.items())
        + f"; load average {' '.join(f'{v:.1f}' for v in os.getloadavg())}")


@contextlib.contextmanager
def timed_stages(stages: dict[str, float]):
    """CPU seconds spent in each stage of a clip's frames, summed into `stages` (wrappers
    around what `clip_frames` calls, removed on exit; the encoder is timed by the caller)."""
    from app.render import overlay, renderer
    from app.render.motion import ArmIK

    gl = "GL (pose, render, read pixels)"
    targets = [(renderer.SceneRenderer, "render_moving", gl),
               (renderer.SceneRenderer, "render_posed", gl),  # before the redrawn boxes
               (ArmIK, "pose", "IK"), (overlay.ClipOverlay, "draw", "labels (in between)"),
               (overlay, "draw_overlay", "labels (stills)")]
    saved = []
    for owner, name, label in targets:
        function = owner.__dict__.get(name)
        if function is None:  # not in this tree's code
            continue
        stages.setdefault(label, 0.0)

        def wrapper(*args, _f=function, _label=label, **kwargs):
            start = time.process_time()
            try:
                return _f(*args, **kwargs)
            finally:
                stages[_label] += time.process_time() - start

        saved.append((owner, name, function))
        setattr(owner, name, wrapper)
    try:
        yield stages
    finally:
        for owner, name, function in saved:
            setattr(owner, name, function)


async def clip_participant(client, index: int, steps: int, think: tuple[float, float],
                           timings: dict[str, list[float]]) -> None:
    """One participant through `steps` joint steps; times every request and clip readiness."""
    from tests.bots import Bot

    rng = np.random.default_rng(index)
    bot = Bot(rng, simulated=True)

    async def timed(name: str, method: str, url: str, **kw):
        t0 = time.perf_counter()
        response = await client.request(method, url, **kw)
        timings[name].append(time.perf_counter() - t0)
        response.raise_for_status()
        return response

    async def pause(mean: float) -> None:
        await asyncio.sleep(mean * (0.5 + rng.random()))

    data = (await timed("POST sessions", "POST", "/api/v1/studies/study_a/sessions",
                        json={"recruitment": {}, "label": f"bench-{index}"})).json()
    token, page = data["token"], data["page"]
    done, committed = 0, 0.0
    fetches: list[asyncio.Future] = []

    async def fetch_clip(url: str, since: float) -> None:
        response = await client.get(f"{url}.{CLIP_FORMAT}")
        if response.status_code == 503:  # overloaded: the page shows the stills
            timings["clips refused (stills shown)"].append(time.perf_counter() - since)
            return
        response.raise_for_status()
        timings["clip ready after the commit"].append(time.perf_counter() - since)

    while page["kind"] != "complete" and done < steps:
        ctx = page["context"]
        for key in ("image_url", "before_image_url", "after_image_url"):
            if key in ctx:
                await timed("GET image", "GET", ctx[key])
        if page["kind"] == "feedback" and ctx.get("clip_url"):  # loads while they read
            fetches.append(asyncio.ensure_future(fetch_clip(ctx["clip_url"], committed)))
        await pause(think[1] if page["kind"] == "feedback" else think[0]
                    if page["kind"] == "action" else 0.3)
        body = {"position": page["position"], "kind": page["kind"], "payload": bot.answer(page)}
        done += page["kind"] == "feedback"
        page = (await timed(f"submit {page['kind']}", "POST", f"/api/v1/sessions/{token}/submit",
                            json=body)).json()
        committed = time.perf_counter()  # the response came: the submission has committed
    await asyncio.gather(*fetches)


CLIP_FORMAT = "mp4"
READY = ("clip ready after the commit", "clips refused (stills shown)")


async def clip_level(n: int, steps: int, think: tuple[float, float], pool: int,
                     motion: bool = True) -> dict:
    """A live server with a render pool of `pool` and `n` participants at once (`motion` False:
    Study A with ``motion = false``, the control without clips)."""
    import tempfile
    from collections import defaultdict
    from pathlib import Path

    import httpx
    from serve import free_port, fresh_database, start_server

    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        study = None
        if not motion:
            source = Path(__file__).resolve().parents[1] / "studies" / "study_a.toml"
            study = Path(tmp) / "study_a.toml"
            text = source.read_text()
            study.write_text(text.replace("feedback_optional = false",
                                          "feedback_optional = false\nmotion = false"))
        proc = start_server(Path(tmp), port, pool, 4, fresh_database(Path(tmp), None), study)
        try:
            health = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=10).json()
            cpu0 = server_cpu(proc.pid)
            timings: dict[str, list[float]] = defaultdict(list)
            limits = httpx.Limits(max_connections=n + 10)
            async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=120,
                                         limits=limits) as client:
                t0 = time.perf_counter()
                await asyncio.gather(*(clip_participant(client, i, steps, think, timings)
                                       for i in range(n)))
                wall = time.perf_counter() - t0
            cpu = {k: v - cpu0.get(k, 0.0) for k, v in server_cpu(proc.pid).items()}
        finally:
            proc.terminate()
            proc.wait(30)
    others = [v for k, vs in timings.items() if k not in READY for v in vs]
    renderer = health.get("gl", {}).get("renderer")
    print(f"\nN={n} participants x {steps} steps, think {think[0]}/{think[1]} s (action/"
          f"feedback, +-50 %), render pool {pool}, motion {motion}, GL_RENDERER {renderer}, "
          f"wall {wall:.0f} s, load average after it "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    for name in sorted(timings):
        values = timings[name]
        print(f"  {name:30s} n={len(values):4d} p50 {ms(values):7.0f} ms  p95 "
              f"{ms(values, 95):7.0f} ms  max {1000 * max(values):7.0f} ms")
    print(f"  {'every other request':30s} n={len(others):4d} p50 {ms(others):7.0f} ms  p95 "
          f"{ms(others, 95):7.0f} ms")
    print("  server CPU seconds (cores busy on average): " + ", ".join(
        f"{k} {v:.1f} ({v / wall:.2f})" for k, v in sorted(cpu.items())))
    refused = len(timings[READY[1]])
    print(f"  clips refused under overload: {refused} of {refused + len(timings[READY[0]])}")
    return {"ready": timings[READY[0]] or [float("nan")], "others": others}


def server_cpu(root: int) -> dict[str, float]:
    """CPU seconds so far of the server process `root` and its descendants, by role: the web
    process, the render workers (they map a GL driver), the other children (learner updates)."""
    from pathlib import Path

    parent, ticks = {}, {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # gone meanwhile
            continue
        pid = int(stat.parent.name)
        parent[pid], ticks[pid] = int(fields[1]), int(fields[11]) + int(fields[12])
    roles: dict[str, float] = {}
    for pid in ticks:
        up = pid
        while up not in (root, 0, 1) and up in parent:
            up = parent[up]
        if up != root:
            continue
        if pid == root:
            role = "web process"
        else:
            try:
                maps = Path(f"/proc/{pid}/maps").read_text()
            except OSError:
                continue
            role = "render workers" if ("libEGL" in maps or "libGL" in maps) else "other children"
        roles[role] = roles.get(role, 0.0) + ticks[pid] / os.sysconf("SC_CLK_TCK")
    return roles


def clip_bench(args: argparse.Namespace) -> None:
    global CLIP_FORMAT
    import sys
    from pathlib import Path

    from app.render.clip import clip_format

    CLIP_FORMAT = clip_format()
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/serve.py
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.bots
    from app.web.images import VIEW

    clip_process(args.clip_count)
    clip_process(args.clip_count, *served_clip_size(), VIEW)  # what the feedback page gets
    from app.render.renderer import gl_info

    print(f"GL_RENDERER (this process): {gl_info().get('renderer')}, {os.cpu_count()} CPUs, "
          f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    think = (args.think_action, args.think_feedback)
    results = {n: asyncio.run(clip_level(n, args.steps, think, args.pool))
               for n in args.participants}
    if args.control:  # the same load without clips: what the clips cost the request path
        control = asyncio.run(clip_level(args.participants[-1], args.steps, think, args.pool,
                                         motion=False))
        print(f"control, N={args.participants[-1]} with motion = false: other requests p95 "
              f"{ms(control['others'], 95):.0f} ms")
    base = results[args.participants[0]]
    for n, r in results.items():
        ready, others = ms(r["ready"], 95), ms(r["others"], 95)
        print(f"N={n}: clip ready p95 {ready:.0f} ms ({ready / ms(base['ready'], 95):.2f}x the "
              f"N={args.participants[0]} baseline); other requests p95 {others:.0f} ms "
              f"({others / ms(base['others'], 95):.2f}x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--clips", action="store_true", help="the motion-clip benchmark")
    parser.add_argument("--clip-count", type=int, default=12)
    parser.add_argument("--participants", type=int, nargs="+", default=[1, 30])
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--think-action", type=float, default=5.0)
    parser.add_argument("--think-feedback", type=float, default=10.0)
    parser.add_argument("--control", action="store_true",
                        help="also run the largest level with motion = false")
    parser.add_argument("--stills", action="store_true", help="a step's stills, by stage")
    parser.add_argument("--still-steps", type=int, default=40)
    parser.add_argument("--against", metavar="TREE",
                        help="--stills: the former way's labels from this checkout's overlay")
    args = parser.parse_args()
    if args.stills:
        os.environ.setdefault("LP_NUM_THREADS", "1")  # as in the render workers
        stills_bench(args.still_steps, args.rounds, args.against)
        return
    if args.clips:
        clip_bench(args)
        return
    print(f"{W}x{H}, {args.frames} distinct uncached states per domain, MUJOCO_GL="
          f"{os.environ['MUJOCO_GL']}, {os.cpu_count()} CPUs")
    for domain in DOMAINS:
        per_domain(domain, args.frames)
    from app.render.renderer import gl_info

    print(f"GL_RENDERER: {gl_info().get('renderer')}")
    page_picture_cost(max(2, args.frames // 4), args.rounds)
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
