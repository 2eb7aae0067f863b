"""Every CLI command that takes a study id names the known studies for an unknown one.

The commands are found in the CLI's own parser (an argument called `study` that is not a file),
so a command added later with a study argument fails here until it has a case below.
"""

from __future__ import annotations

import argparse
import contextlib
import pathlib

import pytest
from sqlalchemy import select

from app.cli import COMMANDS, build_parser, main
from app.db.models import Study, StudyVersion
from tests.conftest import SERVER_STUDIES

TYPO = "test_aa"


@pytest.fixture
def db_url(tmp_path):
    """SQLite only: the message comes from one query, the same on PostgreSQL."""
    from tests.conftest import migrate

    url = f"sqlite:///{tmp_path / 'unknown.sqlite'}"
    migrate(url)
    return url


def _cases(url: str, out: pathlib.Path) -> dict[str, list[str]]:
    """{command (and action): its argv with the typo} for every command taking a study id."""
    return {
        "bots": ["bots", "--url", "http://testserver", "--study", TYPO, "--no-images"],
        "evaluate": ["evaluate", "--study", TYPO, "--url", url, "--out", str(out), "--quiet"],
        "export": ["export", "--study", TYPO, "--url", url, "--out", str(out)],
        "lab-token": ["lab-token", TYPO, "--url", url],
        "users grant": ["users", "grant", "eve", "--study", TYPO, "--url", url],
        "users revoke": ["users", "revoke", "eve", "--study", TYPO, "--url", url],
    }


def _takes_a_study(parser: argparse.ArgumentParser) -> bool:
    """Whether a subcommand's parser has a study-id argument (a FILE one does not count)."""
    return any(a.dest == "study" and a.type is not pathlib.Path for a in parser._actions)


def test_every_command_that_takes_a_study_id_has_a_case():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    taking = {name for name in COMMANDS if _takes_a_study(sub.choices[name])}
    cased = {case.split()[0] for case in _cases("sqlite://", pathlib.Path("."))}
    assert taking == cased, f"add a case for {taking - cased}" if taking - cased else cased


@pytest.mark.parametrize("case", list(_cases("sqlite://", pathlib.Path("."))))
def test_an_unknown_study_is_named_with_the_known_ones(case, app_client, tmp_path, monkeypatch,
                                                        capsys):
    import httpx

    from app.admin.auth import create_user

    monkeypatch.setenv("IMPLIED_STUDIES", "[]")  # the configured study files: none
    with app_client.app.state.sessionmaker() as db:
        create_user(db, "eve", "correct horse battery", "experimenter")
        db.commit()
    # the bots' HTTP client is the in-process app (kept open: it is the test's)
    monkeypatch.setattr(httpx, "Client", lambda **kw: contextlib.nullcontext(app_client))
    url = app_client.app.state.settings.database_url
    assert main(_cases(url, tmp_path / "out")[case]) == 2
    err = capsys.readouterr().err
    assert f"unknown study '{TYPO}'; did you mean 'test_a'? known: test_a, test_b" in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_users_grant_loads_the_study_file_when_no_server_has(db_url, monkeypatch, capsys):
    from app.admin.auth import create_user
    from app.db.engine import make_engine, make_sessionmaker

    monkeypatch.setenv("IMPLIED_STUDIES", "[]")
    engine = make_engine(db_url)
    with make_sessionmaker(engine)() as db:
        create_user(db, "eve", "correct horse battery", "experimenter")
        db.commit()
    study = SERVER_STUDIES / "test_b.toml"
    assert main(["users", "grant", "eve", "--study", "test_b", "--study-file", str(study),
                 "--url", db_url]) == 0
    out = capsys.readouterr().out
    assert f"loaded study 'test_b' from {study} (version 1, config " in out
    assert "'eve' named on 'test_b'; named: eve (granted: eve)" in out
    monkeypatch.setenv("IMPLIED_STUDIES", f'["{study}"]')  # the configured files are looked in
    assert main(["lab-token", "test_b", "--url", db_url]) == 0
    assert "loaded study" not in capsys.readouterr().err  # in the database now: not loaded again
    assert main(["users", "grant", "eve", "--study", "test_bb", "--url", db_url]) == 2
    assert ("unknown study 'test_bb'; did you mean 'test_b'? known: test_b (looked in the "
            "database and in 1 study file(s))") in capsys.readouterr().err
    with make_sessionmaker(engine)() as db:
        assert list(db.scalars(select(Study.id))) == ["test_b"]
        assert len(list(db.scalars(select(StudyVersion.id)))) == 1
    engine.dispose()
