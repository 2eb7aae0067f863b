"""Every response says what it cost the server (Server-Timing): the app's turnaround and, within
it, its SQL statements (what `implied bots` reports next to the client's time)."""

from __future__ import annotations

from app.bots import parse_server_timing
from app.web.middleware import server_timing
from tests.bots import start


def test_server_timing_names_the_app_and_the_database(app_client):
    token, _ = start(app_client, "test_a")
    response = app_client.get(f"/api/v1/sessions/{token}")
    header = response.headers["server-timing"]
    timing = parse_server_timing(header)
    assert set(timing) == {"app", "db"}
    assert 0 < timing["db"] <= timing["app"]
    queries = int(header.split('desc="', 1)[1].split(" ", 1)[0])
    assert queries >= 1
    health = parse_server_timing(app_client.get("/healthz").headers["server-timing"])
    assert health["app"] >= 0 and health["db"] >= 0


def test_server_timing_reads_back():
    value = server_timing(12.34, 0.0051, 3)
    assert value == 'app;dur=12.3, db;dur=5.1;desc="3 queries"'
    assert parse_server_timing(value) == {"app": 12.3, "db": 5.1}
    assert parse_server_timing("app;dur=x, cache;desc=hit") == {}
