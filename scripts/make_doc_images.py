"""Render docs/img/<domain>.png: one mid-task picture per domain for the README and docs/domains.md.

Usage: .venv/bin/python scripts/make_doc_images.py   (needs a GL backend; MUJOCO_GL=egl default)
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from app.domains import get_domain  # noqa: E402
from app.domains.base import State  # noqa: E402
from app.render import render_png  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "img"

# domain -> (initial state, moves (item, target) in order, highlight): every place in use.
SHOWCASE = {
    "sandwich": ("1", [("bread_slice1", "sandwich"), ("cheese1", "sandwich"), ("ham", "workspace"),
                       ("tomato1", "workspace"), ("bacon", "robot_hand"),
                       ("cucumber1", "human_hand")], ("robot:bacon", "human:cucumber1")),
    "pizza": ("combo", [("sauce1", "pizza"), ("cheese1", "pizza"), ("pepperoni", "pizza"),
                        ("ham", "workspace"), ("greenpepper", "workspace"),
                        ("blackolive", "robot_hand")], ("robot:blackolive", "human:pepperoni")),
    "block_sorting": ("1", [("blue_square", "red"), ("pink_polygon", "green"),
                            ("yellow_trapezoid", "robot_hand"), ("pink_square", "human_hand")],
                      ("robot:yellow_trapezoid", "human:pink_square")),
}


def showcase_state(domain: str) -> State:
    """The domain's showcase: its initial state with the listed items moved."""
    which, moves, _ = SHOWCASE[domain]
    state = get_domain(domain).initial_state(which)
    for item, target in moves:
        state = state.move(item, target)
    return state


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for domain, (_, _, highlight) in SHOWCASE.items():
        path = OUT / f"{domain}.png"
        path.write_bytes(render_png(domain, showcase_state(domain), 640, 480, highlight))
        print(f"wrote {path.relative_to(OUT.parent.parent)}")


if __name__ == "__main__":
    main()
