"""The overview's render card: the experimenter sees the render queue and the refused clips."""

from __future__ import annotations

from tests.admin.conftest import login


def test_the_overview_shows_this_process_render_queue_and_refusals(client):
    from app.web.images import media_pool

    login(client)
    html = client.get("/admin/").text
    assert "Render load (this server process)" in html and "Clips refused: 0" in html
    pool = media_pool(client.app)
    pool.clips_refused, pool.clips_late = 3, 2
    pool.asked["still"], pool.rendered["still"] = 10, 4
    html = client.get("/admin/").text
    assert "Clips refused: 3; clips not ready in time: 2" in html
    assert "Pictures asked 10, drawn 4" in html and "60 % served without drawing" in html
    assert "shared by every server process" in html
