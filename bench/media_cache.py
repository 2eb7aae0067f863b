"""Hit rate of the shared media cache over a simulated study (issue 26): bots on the paper's
studies, every picture and clip their pages show, counted exactly in one process.

Each study (shipped Study A and Study B) runs `--participants` simulated humans
(`Bot(simulated=True)`) one after another through the JSON API of an in-process app, each for
`--steps` joint steps, fetching every picture and clip once per participant (a browser caches
them: the URLs are immutable). The pool counts what was asked and what was drawn; a cache that
records who put each entry tells the hits across participants (the shared cache's gain) from
those within one participant (a Before picture is the previous After, untagged). Pictures are
drawn at `--size` (the keys differ by size only, so the hit rate does not depend on it).

    .venv/bin/python bench/media_cache.py --participants 20 --steps 12
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.render.cache import RenderCache  # noqa: E402
from app.render.store import MediaStore  # noqa: E402


class Attributed(RenderCache):
    """The shared cache, remembering which participant drew each entry."""

    def __init__(self, store: MediaStore) -> None:
        super().__init__(store=store)
        self.current = -1
        self.owner: dict = {}
        self.found: Counter[str] = Counter()  # "own" / "other" participant's render

    def get(self, key):  # noqa: ANN001, ANN201
        frame = super().get(key)
        if frame is not None:
            self.found["own" if self.owner.get(key) == self.current else "other"] += 1
        return frame

    def put(self, key, frame) -> None:  # noqa: ANN001
        self.owner.setdefault(key, self.current)
        super().put(key, frame)


def walk(client, study: str, bot, steps: int) -> int:  # noqa: ANN001
    """One participant: `steps` joint steps, every medium its pages show; the steps done."""
    from app.render.clip import clip_format
    from tests.bots import start, submit

    token, page = start(client, study, label=None)
    seen: set[str] = set()
    done = 0
    while page["kind"] != "complete" and done < steps:
        ctx = page["context"]
        urls = [ctx.get(k) for k in ("image_url", "before_image_url", "after_image_url")]
        urls += [f"{ctx['clip_url']}.{clip_format()}"] if ctx.get("clip_url") else []
        for url in urls:
            if url and url not in seen:
                seen.add(url)
                assert client.get(url).status_code == 200, url
        done += page["kind"] == "feedback"
        response = submit(client, token, page, bot.answer(page))
        assert response.status_code == 200, response.text
        page = response.json()
    return done


def run_study(study: Path, participants: int, steps: int, size: tuple[int, int],
              workdir: Path) -> None:
    from app.bots import Bot
    from app.main import create_app
    from tests.conftest import TestClient, make_settings, migrate

    url = f"sqlite:///{workdir / f'{study.stem}.sqlite'}"
    migrate(url)
    settings = make_settings(url, workdir / study.stem, studies=[study],
                             render_width=size[0], render_height=size[1])
    app = create_app(settings)
    cache = app.state.media_cache = Attributed(app.state.media_cache.store)
    t0, c0 = time.perf_counter(), time.process_time()
    with TestClient(app) as client:
        total = 0
        for i in range(participants):
            cache.current = i
            total += walk(client, study.stem, Bot(np.random.default_rng(i), simulated=True),
                          steps)
        load = app.state.media_pool.load()
    print(f"\n{study.stem}: {participants} simulated participants, {total} steps, "
          f"{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} CPU s")
    for kind in ("still", "clip"):
        asked, drawn = load[f"{kind}s_asked"], load[f"{kind}s_rendered"]
        if asked:
            print(f"  {kind}s: {asked} asked, {drawn} drawn: {1 - drawn / asked:.1%} "
                  f"served without drawing")
    asked = load["stills_asked"] + load["clips_asked"]
    drawn = load["stills_rendered"] + load["clips_rendered"]
    print(f"  all media: {1 - drawn / asked:.1%} without drawing; cache hits from another "
          f"participant's render {cache.found['other']}, from the same participant's "
          f"{cache.found['own']} (of {asked} asked)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=20)
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--size", type=int, nargs=2, default=(320, 240))
    parser.add_argument("--studies", nargs="+", default=["study_a", "study_b"])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.studies:
            run_study(ROOT / "studies" / f"{name}.toml", args.participants, args.steps,
                      tuple(args.size), Path(tmp))


if __name__ == "__main__":
    main()
