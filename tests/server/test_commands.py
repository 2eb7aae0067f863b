"""`implied migrate` and `implied serve` (uvicorn replaced by a recorder)."""

from __future__ import annotations

from sqlalchemy import create_engine, inspect

from app.cli import main


def test_migrate_creates_the_schema_from_any_cwd(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    url = f"sqlite:///{tmp_path / 'sub' / 'x.sqlite'}"
    assert main(["migrate", "--url", url]) == 0
    engine = create_engine(url)
    assert {"sessions", "steps", "alembic_version"} <= set(inspect(engine).get_table_names())
    engine.dispose()
    assert "head" in capsys.readouterr().out


def test_serve_migrates_sqlite_and_prints_the_participant_url(tmp_path, monkeypatch, capsys):
    import uvicorn

    from tests.conftest import SERVER_STUDIES

    calls = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.update(app=app, **kw))
    url = f"sqlite:///{tmp_path / 'serve.sqlite'}"
    monkeypatch.setenv("IMPLIED_DATABASE_URL", url)
    monkeypatch.setenv("IMPLIED_VAR_DIR", str(tmp_path / "var"))
    study = SERVER_STUDIES / "test_a.toml"
    assert main(["serve", "--port", "8123", "--study", str(study)]) == 0
    assert "http://127.0.0.1:8123/start/test_a" in capsys.readouterr().out
    assert calls["port"] == 8123 and calls["host"] == "127.0.0.1"
    assert calls["app"].state.settings.studies == [study.resolve()]
    engine = create_engine(url)
    assert "sessions" in inspect(engine).get_table_names()
    engine.dispose()
