"""App assembly: health, OpenAPI, bearer auth, security headers, state images, settings."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from app.config import Settings
from app.web.middleware import TokenRedactor
from tests.bots import Bot, run_session, start

API = "/api/v1"


@pytest.fixture
def sqlite_client(tmp_path, _migrated_templates):
    """An app on a SQLite copy only: these checks do not depend on the backend."""
    import shutil

    from app.main import create_app
    from tests.conftest import TestClient, make_settings

    path = tmp_path / "implied.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    with TestClient(create_app(make_settings(f"sqlite:///{path}", tmp_path))) as client:
        yield client


def test_healthz_reports_db_and_render(sqlite_client):
    response = sqlite_client.get("/healthz")
    body = response.json()
    assert set(body) == {"status", "db", "render", "gl"}
    assert body["db"] == "ok"
    assert (response.status_code == 200) == (body["render"] == "ok")


def test_openapi_lists_the_participant_api(sqlite_client):
    spec = sqlite_client.get("/openapi.json").json()
    paths = spec["paths"]
    assert f"{API}/studies/{{study_id}}/sessions" in paths
    assert f"{API}/sessions/{{token}}/submit" in paths
    assert "409" in paths[f"{API}/sessions/{{token}}/submit"]["post"]["responses"]
    assert sqlite_client.get("/docs").status_code == 404  # no third-party Swagger assets


def test_bearer_token_works_like_the_path(sqlite_client):
    token, page = start(sqlite_client, "test_a")
    headers = {"Authorization": f"Bearer {token}"}
    assert sqlite_client.get(f"{API}/session", headers=headers).json() == page
    response = sqlite_client.post(f"{API}/session/submit", headers=headers, json={
        "position": page["position"], "kind": "consent", "payload": {"consent": True}})
    assert response.status_code == 200 and response.json()["kind"] == "demographics"
    assert sqlite_client.get(f"{API}/session").status_code == 401


def test_security_headers_and_no_store(sqlite_client):
    token, _ = start(sqlite_client, "test_a")
    response = sqlite_client.get(f"{API}/sessions/{token}")
    assert response.headers["referrer-policy"] == "no-referrer"
    assert response.headers["cache-control"] == "no-store"
    assert "default-src 'self'" in response.headers["content-security-policy"]


def test_completion_redirect_only_on_the_complete_page(sqlite_client):
    record = run_session(sqlite_client, "test_a", Bot(np.random.default_rng(4)))
    codes = [s.context.get("completion_code") for s in record.submissions]
    assert codes == [None] * len(codes)
    assert len(record.final["context"]["completion_code"]) == 10


def test_state_images_belong_to_their_session(sqlite_client):
    from app.render.probe import render_status

    record = run_session(sqlite_client, "test_a", Bot(np.random.default_rng(6)),
                         stop_at="feedback")
    ctx = record.final["context"]
    other, _ = start(sqlite_client, "test_a")
    stolen = ctx["after_image_url"].replace(record.token, other)
    assert sqlite_client.get(stolen).status_code == 404
    assert sqlite_client.get(f"/s/{record.token}/img/e999t0.jpg").status_code == 404
    if render_status() != "ok":
        pytest.skip(f"no GL backend: {render_status()}")
    for url in (ctx["before_image_url"], ctx["after_image_url"]):
        response = sqlite_client.get(url)
        assert response.status_code == 200
        assert response.headers["content-type"] == "image/jpeg"
        assert response.content[:2] == b"\xff\xd8"


def test_tokens_are_redacted_in_access_logs():
    record = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1,
                               '%s - "%s %s HTTP/%s" %d', ("1.2.3.4", "GET",
                               "/s/abcdefghijklmnopqrstuvwxyz0123456789ABCDEFG/img/e1t0.jpg",
                               "1.1", 200), None)
    TokenRedactor().filter(record)
    assert "abcdefghijklmnop" not in record.getMessage()
    assert "/s/<token>/img/e1t0.jpg" in record.getMessage()


def test_settings_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("IMPLIED_DATABASE_URL", "sqlite:///x.sqlite")
    monkeypatch.setenv("IMPLIED_UPDATE_WORKERS", "3")
    settings = Settings(_env_file=None, var_dir=tmp_path)
    assert settings.database_url == "sqlite:///x.sqlite" and settings.update_workers == 3
    key = settings.resolved_secret_key()
    assert len(key) >= 32 and settings.resolved_secret_key() == key


def test_updates_computed_in_a_process_pool(tmp_path, _migrated_templates):
    """The deployed default computes updates in a spawned process; results are the same rows."""
    import shutil

    from sqlalchemy import select

    from app.db import models as m
    from app.main import create_app
    from tests.conftest import TestClient, make_settings
    from tests.server.test_bot_sessions import check_stored

    path = tmp_path / "implied.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    settings = make_settings(f"sqlite:///{path}", tmp_path, update_processes=1)
    with TestClient(create_app(settings)) as client:
        record = run_session(client, "test_a", Bot(np.random.default_rng(8), simulated=True))
        check_stored(client.app, record, "test_a")
        with client.app.state.sessionmaker() as db:
            assert db.scalars(select(m.LearnerUpdate.status)).all()


def test_every_learner_parameter_is_a_study_config_value():
    """A study file can set everything LearnerConfig has except the per-condition model."""
    import dataclasses

    from app.learning.learner import LearnerConfig
    from app.study.config import LearningSpec

    learner = {f.name for f in dataclasses.fields(LearnerConfig)} - {"implication"}
    assert learner == set(LearningSpec.model_fields)
    defaults = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    assert LearningSpec().model_dump() == {k: defaults[k] for k in learner}  # one appendix table


@pytest.mark.parametrize(("section", "line", "named"), [
    ("[learning]", "tau = 1.5", "tau"),
    ("[learning]", 'criterion = "newton"', "criterion"),
    ("[learning]", "knn_k = 0", "knn_k"),
    (None, 'implication = "oracle"', "oracle"),
    (None, 'implication = "llm_hb"', "offline baseline"),
])
def test_learner_values_are_refused_when_the_study_loads(tmp_path, section, line, named):
    """A bad learner value stops the load with its name, not a participant's request later."""
    from app.db import models as m
    from app.db.engine import make_engine, make_sessionmaker
    from app.study.config import check_study, parse_study
    from app.study.loading import load_studies

    source = (Path(__file__).parent / "studies" / "test_a.toml").read_text()
    if section is None:
        assert 'implication = "fixed"' in source
        source = source.replace('implication = "fixed"', line, 1)
    else:
        source = source.replace(f"{section}\n", f"{section}\n{line}\n", 1)
    config = parse_study(source)  # the schema alone cannot see these
    with pytest.raises(ValueError, match=named):
        check_study(config)
    path = tmp_path / "bad.toml"
    path.write_text(source)
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    m.Base.metadata.create_all(make_engine(url))
    with make_sessionmaker(make_engine(url))() as db:
        with pytest.raises(ValueError, match=named):
            load_studies(db, [path])
        assert db.query(m.StudyVersion).count() == 0


def test_processes_starting_together_share_one_generated_secret(tmp_path):
    """Racing first starts on a fresh var dir all end up with the same key, and no stray files."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(4) as pool:
        keys = set(pool.map(_generated_secret, [str(tmp_path)] * 8))
    assert len(keys) == 1 and len(keys.pop()) >= 32
    assert [p.name for p in tmp_path.iterdir()] == ["secret_key"]
    assert (tmp_path / "secret_key").stat().st_mode & 0o777 == 0o600


def _generated_secret(var_dir: str) -> str:
    return Settings(_env_file=None, var_dir=Path(var_dir), secret_key=None).resolved_secret_key()


def test_an_empty_key_file_is_refused_not_used(tmp_path):
    (tmp_path / "secret_key").write_text("\n")
    with pytest.raises(RuntimeError, match="empty"):
        Settings(_env_file=None, var_dir=tmp_path, secret_key=None).resolved_secret_key()


def test_a_filesystem_without_hard_links_still_gets_one_private_key(tmp_path, monkeypatch):
    import os

    def no_links(src, dst):
        raise OSError(95, "Operation not supported")

    monkeypatch.setattr(os, "link", no_links)
    settings = Settings(_env_file=None, var_dir=tmp_path, secret_key=None)
    key = settings.resolved_secret_key()
    assert len(key) >= 32 and settings.resolved_secret_key() == key
    assert [p.name for p in tmp_path.iterdir()] == ["secret_key"]
    assert (tmp_path / "secret_key").stat().st_mode & 0o777 == 0o600
