"""A study file changed mid-study is visible (issue 21): startup logs the new version, the wide
table and dictionary keep each form of a changed question apart, and `implied evaluate` refuses
to pool versions whose analysed settings differ unless asked (the report then lists them)."""

from __future__ import annotations

import csv
import json
import logging

import numpy as np
import pytest

from app.cli import main
from app.export import tables
from tests.bots import Bot, run_session
from tests.conftest import SERVER_STUDIES, TestClient, make_settings
from tests.export.conftest import wait_for_updates

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)

SEVEN = 'choices = ["1", "2", "3", "4", "5", "6", "7"]'
EIGHT = 'choices = ["1", "2", "3", "4", "5", "6", "7", "8"]'


@pytest.fixture(scope="module")
def two_versions(tmp_path_factory):
    """Two bot sessions on the 1–7 scale, then the file edited to 1–8 and two more (SQLite);
    the log records of the second start."""
    from tests.admin.conftest import admin_app
    from tests.conftest import migrate

    tmp = tmp_path_factory.mktemp("versions")
    path = tmp / "test_v.toml"
    text = (SERVER_STUDIES / "test_a.toml").read_text().replace('id = "test_a"', 'id = "test_v"', 1)
    assert SEVEN in text
    url = f"sqlite:///{tmp / 'study.sqlite'}"
    migrate(url)
    at = text.index('name = "robot_learned"')  # the post-study scale (demographics keep 1–7)
    edited = text[:at] + text[at:].replace(SEVEN, EIGHT, 1).replace("7 = str", "8 = str", 1)
    handler, logger = _Records(), logging.getLogger("app.study.loading")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        for n, source in enumerate((text, edited)):
            path.write_text(source)
            with TestClient(admin_app(make_settings(url, tmp, studies=[path]))) as client:
                for seed in (2 * n, 2 * n + 1):
                    run_session(client, "test_v", Bot(np.random.default_rng(seed)))
                wait_for_updates(client)
                with client.app.state.sessionmaker() as db:
                    data = tables.build(db, "test_v", names=("participants_wide", "questions"))
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    return url, data, handler.messages


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.messages: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append((record.levelno, record.getMessage()))


def test_startup_logs_the_new_version_and_what_of_the_analysis_changed(two_versions):
    _, _, messages = two_versions
    assert [level for level, _ in messages] == [logging.INFO, logging.WARNING]
    assert "study 'test_v': new version 1" in messages[0][1]
    new = messages[1][1]
    assert "new version 2" in new and "instead of version 1" in new
    assert "analysed settings changed: post_study" in new and "--pool-versions" in new


def test_the_wide_table_and_dictionary_keep_each_form_of_a_changed_question(two_versions,
                                                                            tmp_path):
    url, data, _ = two_versions
    (row1, row2, row3, row4) = sorted(data["participants_wide"], key=lambda r: r["session_id"])
    assert {r["study_version_id"] for r in (row1, row2)} == {1}
    for r in (row1, row2):
        assert r["post_study.robot_learned.v1"] is not None
        assert r["post_study.robot_learned.v2"] is None
    for r in (row3, row4):
        assert r["post_study.robot_learned.v1"] is None
        assert r["post_study.robot_learned.v2"] is not None
    assert "post_study.comments" in row1 and "post_study.robot_learned" not in row1
    assert main(["export", "--study", "test_v", "--out", str(tmp_path / "x"), "--url", url]) == 0
    with (tmp_path / "x" / "data-dictionary.csv").open(newline="") as fh:
        entries = {r["column"]: r for r in csv.DictReader(fh) if r["table"] == "participants_wide"}
    assert entries["post_study.robot_learned.v1"]["choices"].endswith("7, 7")
    assert entries["post_study.robot_learned.v2"]["choices"].endswith("8, 8")
    assert entries["post_study.robot_learned.v2"]["study_versions"] == "2"
    assert entries["post_study.comments"]["study_versions"] == "1 | 2"
    assert "study versions 1, 2" in entries["post_study.comments"]["meaning"]


def test_evaluate_refuses_to_pool_changed_versions_unless_asked(two_versions, tmp_path, capsys):
    url, _, _ = two_versions
    args = ["evaluate", "--study", "test_v", "--url", url, "--methods", "human",
            "--horizon", "eval", "--variants", "both", "--taus", "", "--n-jobs", "1", "--quiet",
            "--set", "max_iteration=20", "--out", str(tmp_path / "report")]
    typo = [a if a != "test_v" else "test_vv" for a in args]
    assert main(typo) == 2
    assert "unknown study 'test_vv'; did you mean 'test_v'?" in capsys.readouterr().err
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "analysed settings differ" in err and "changed: post_study" in err
    assert "version 1 (config " in err and "version 2 (config " in err
    assert not (tmp_path / "report").exists()
    assert main([*args, "--study-version", "2"]) == 2  # two participants: too few, but not pooled
    assert "from >= 3 participants" in capsys.readouterr().err
    assert main([*args, "--pool-versions"]) == 0
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    versions = report["cohort"]["versions"]
    assert [(v["study_version_id"], v["sessions"]) for v in versions] == [(1, 2), (2, 2)]
    assert report["cohort"]["pooled_versions"] is True
    assert versions[0]["analysed_hash"] != versions[1]["analysed_hash"]
    html = (tmp_path / "report" / "report.html").read_text()
    assert "they were pooled on request" in html
    assert all(f"<code>{v['content_hash']}</code>" in html for v in versions)
