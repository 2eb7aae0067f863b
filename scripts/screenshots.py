"""Screenshots of every participant page kind, desktop (1280x900) and phone (390x844), for the docs.

Runs the real app (uvicorn in a thread, a fresh SQLite DB, the short test studies, real MuJoCo
pictures) and Debian's chromium through Playwright, clicks through Study A and Study B like a
participant and saves the first page of each kind to docs/screenshots/<kind>.png and
<kind>_phone.png, plus the feedback page scrolled to its last label row, the picture dialog, a
failed send, and the "already answered" notice.

Usage: .venv/bin/python scripts/screenshots.py [--out docs/screenshots] [--study test_a ...]
(needs a GL backend, MUJOCO_GL=egl by default, and /usr/bin/chromium)
"""

from __future__ import annotations

import argparse
import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parent.parent
STUDIES = REPO / "tests" / "server" / "studies"
CHROMIUM = "/usr/bin/chromium"
DESKTOP = {"width": 1280, "height": 900}
PHONE = {"width": 390, "height": 844}
WAIT_MS = 60_000


@contextmanager
def serve(workdir: Path) -> Iterator[str]:
    """The real app on a free loopback port (uvicorn in a thread); yields its base URL."""
    import uvicorn

    from app.commands.migrate import upgrade
    from app.config import Settings
    from app.main import create_app

    url = f"sqlite:///{workdir / 'shots.sqlite'}"
    upgrade(url)
    settings = Settings(_env_file=None, database_url=url, studies=sorted(STUDIES.glob("*.toml")),
                        render_pool_size=0, var_dir=workdir / "var", secret_key="screenshots",
                        update_processes=0)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1", port=port,
                                           log_level="warning", ws="none", http="h11"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(30)


def page_kind(page) -> str:
    """The kind of the page shown ("complete" for the completion page, "start", "error")."""
    if page.locator("#completion-code").count():
        return "complete"
    kind = page.locator("form#step-form input[name=kind]")
    if kind.count():
        return kind.get_attribute("value")
    return "start" if page.locator("form[action*='/start/']").count() else "other"


def settle(page) -> None:
    """Wait until the pictures have arrived and the layout is final."""
    page.wait_for_load_state()
    page.wait_for_function(
        "() => Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)",
        timeout=WAIT_MS)
    page.wait_for_timeout(150)


def fill(page, attempt: int = 0) -> None:
    """Answer the page like a participant would: the first choice everywhere, the next one on
    the next attempt at the same kind of page (a quiz question answered wrongly comes back)."""
    for box in page.locator("form#step-form input[type=checkbox]").all():
        box.check()
    names = page.eval_on_selector_all("form#step-form input[type=radio]",
                                      "els => els.map(e => e.name)")
    for name in dict.fromkeys(names):
        group = page.locator(f'input[type=radio][name="{name}"]')
        if attempt or not page.locator(f'input[type=radio][name="{name}"]:checked').count():
            group.nth(attempt % group.count()).check()
    for field in page.locator("form#step-form input[type=number]").all():
        field.fill("30")
    for field in page.locator("form#step-form textarea").all():
        field.fill("It was fine.")


def submit(page) -> None:
    """Submit the step form and wait for the next page (or the same one refused: any swap)."""
    page.evaluate("window.__shown = document.getElementById('page')")
    page.locator("form#step-form button[type=submit]").click()
    page.wait_for_function("() => document.getElementById('page') !== window.__shown",
                           timeout=WAIT_MS)
    settle(page)


def shoot(page, phone, out: Path, name: str) -> None:
    """`name`.png at desktop size (whole page) and `name`_phone.png of the same URL."""
    settle(page)
    page.screenshot(path=str(out / f"{name}.png"), full_page=True)
    phone.goto(page.url)
    settle(phone)
    phone.screenshot(path=str(out / f"{name}_phone.png"), full_page=True)
    print(f"wrote {name}.png, {name}_phone.png")


def extras(page, out: Path) -> None:
    """The feedback page's special states: scrolled to the last row, zoom, failed send."""
    rows = page.locator("fieldset.label-row")
    if rows.count():
        rows.last.scroll_into_view_if_needed()
        page.screenshot(path=str(out / "feedback_last_row.png"))
        page.evaluate("window.scrollTo(0, 0)")
    page.locator("a[data-zoom]:visible").last.click()  # the After link hides while its clip shows
    page.wait_for_selector("dialog#zoom[open]")
    page.wait_for_timeout(300)
    page.screenshot(path=str(out / "feedback_zoom.png"))
    page.keyboard.press("Escape")
    fill(page)
    page.route("**/s/*", lambda route: route.abort() if route.request.method == "POST"
               else route.continue_())
    page.locator("form#step-form button[type=submit]").click()
    page.wait_for_selector("#send-error:not([hidden])")
    page.screenshot(path=str(out / "send_error.png"))
    page.unroute("**/s/*")
    print("wrote feedback_last_row.png, feedback_zoom.png, send_error.png")


def run_study(browser, base: str, study: str, out: Path, seen: set[str]) -> None:
    """One session of `study` from the welcome page to the code, shooting each new page kind."""
    desktop = browser.new_context(viewport=DESKTOP)
    phone_context = browser.new_context(viewport=PHONE, device_scale_factor=2, is_mobile=True,
                                        has_touch=True)
    page, phone = desktop.new_page(), phone_context.new_page()
    page.goto(f"{base}/start/{study}")
    if "start" not in seen:
        seen.add("start")
        shoot(page, phone, out, "start")
    page.locator("button[type=submit]").click()
    page.wait_for_selector("form#step-form")
    stale_done = "stale" in seen
    previous, attempt = "", 0
    for _ in range(400):
        kind = page_kind(page)
        attempt = attempt + 1 if kind == previous and kind not in ("action", "feedback") else 0
        previous = kind
        name = kind if attempt == 0 else f"{kind}_again"
        if kind == "feedback" and "feedback" in seen and page.locator(
                "input[name=feedback][value=none]").count():
            name = "feedback_optional"  # Study B's: optional Good / Bad, no labels
        if name not in seen:
            seen.add(name)
            shoot(page, phone, out, name)
            if kind == "feedback" and page.locator("fieldset.label-row").count():
                extras(page, out)
                page.reload()
                settle(page)
        if kind == "complete":
            break
        if kind == "action" and not stale_done:  # the same page answered in a second tab
            stale_done = True
            other = desktop.new_page()
            other.goto(page.url)
            fill(page)
            submit(page)
            fill(other)
            submit(other)
            other.screenshot(path=str(out / "stale.png"), full_page=True)
            print("wrote stale.png")
            other.close()
            seen.add("stale")
            continue
        fill(page, attempt)
        submit(page)
    desktop.close()
    phone_context.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "screenshots")
    parser.add_argument("--study", action="append", default=None,
                        help="study ids to run (default: test_a, test_b)")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    args.out.mkdir(parents=True, exist_ok=True)
    seen: set[str] = set()
    with tempfile.TemporaryDirectory() as tmp, serve(Path(tmp)) as base, \
            sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        for study in args.study or ["test_a", "test_b"]:
            run_study(browser, base, study, args.out, seen)
        browser.close()


if __name__ == "__main__":
    main()
