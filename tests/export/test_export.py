"""Export tables round-trip through every format; export -> evaluate reproduces the live run."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from app.evaluation.curves import replay
from app.evaluation.from_tables import traces_from_tables
from app.export import dictionary, tables, writers
from app.export.reader import read_export
from app.learning.learner import LearnerConfig
from tests.export.conftest import bot_study


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Two bot sessions of the test Study A and their tables (one DB for the module)."""
    tmp = tmp_path_factory.mktemp("export")
    with bot_study(tmp, (1, 2)) as (_, client, records):
        with client.app.state.sessionmaker() as db:
            data = tables.build(db, "test_a")
        yield records, data, client.app.state.sessionmaker


def _jsonable(rows):
    """Rows as a JSON reader gives them back, times as aware datetimes."""
    from datetime import datetime

    return [{k: v if isinstance(v, datetime) else json.loads(json.dumps(v))
             for k, v in r.items()} for r in rows]


def test_every_table_has_rows_and_its_documented_columns(exported):
    _, data, _ = exported
    assert set(data) == set(tables.TABLES)
    for name, rows in data.items():
        cols = [c.name for c in tables.columns(name, data)]
        assert rows or name in ("lab_commands", "lab_presses"), name  # (lab mode's: tests/lab)
        assert all(list(r) == cols for r in rows), name
    assert len(data["sessions"]) == 2
    offered = {(r["step_id"], r["agent"]) for r in data["actions_offered"] if r["chosen"]}
    assert len(offered) == 2 * len(data["steps"])  # each agent chose one offered action
    assert len(data["choices"]) == 2 * len(data["steps"])
    assert len(data["explicit_feedback"]) == len(data["steps"])  # Study A: always feedback


def test_what_a_bot_submitted_is_in_the_export(exported):
    records, data, _ = exported
    labels = {(r["step_id"], r["agent"], r["action_key"]): r["acceptable"]
              for r in data["labels"]}
    submitted = [s.payload for rec in records for s in rec.of_kind("feedback")]
    given = sum(len(p["robot_labels"]) + len(p["human_labels"]) for p in submitted)
    assert given == len(labels) > 0
    answers = [s.payload["action"] for rec in records for s in rec.of_kind("action")]
    assert sorted(answers) == sorted(r["human_action"] for r in data["steps"])


def test_quiz_attempts_are_exported_wrong_and_right(exported):
    records, data, _ = exported
    sent = [s.payload["answer"] for rec in records for s in rec.of_kind("quiz")]
    rows = data["quiz_attempts"]
    assert [r["answer"] for r in rows] == sent
    # the bots try the first choice first: wrong in the test study, then the right one
    assert [r["correct"] for r in rows] == [False, True] * len(records)
    assert {r["item"] for r in rows} == {0}
    assert len({r["session_id"] for r in rows}) == len(records)


@pytest.mark.parametrize("fmt", writers.FORMATS)
def test_each_format_reads_back_to_the_same_tables(exported, fmt, tmp_path):
    _, data, _ = exported
    writers.write_export(data, tmp_path, fmt, "test_a", False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["tables"] == {k: len(v) for k, v in data.items()}
    back = read_export(tmp_path)
    for name, rows in data.items():
        assert back[name] == _jsonable(rows), (fmt, name)


def test_data_dictionary_documents_every_column_with_type_and_meaning(tmp_path, exported):
    _, data, _ = exported
    writers.write_export(data, tmp_path, "csv", "test_a", False)
    text = (tmp_path / "data-dictionary.md").read_text()
    for name in data:
        assert f"## {name}" in text
        for c in tables.columns(name, data):
            assert f"| `{c.name}` | {dictionary.column_type(c)} |" in text
    assert "INTEGER" in text and "UTC (timezone-aware)" in text
    derived = text.split("## derived_labels\n")[1].split("\n## ")[0]  # which one to use
    assert "the table to analyse" in derived and "derived_label_history" in derived
    history = text.split("## derived_label_history\n")[1].split("\n## ")[0]
    assert "(use derived_labels)" in history


def test_every_exported_column_has_a_row_in_the_csv_dictionary(tmp_path, exported):
    import csv

    _, data, _ = exported
    writers.write_export(data, tmp_path, "csv", "test_a", False)
    with (tmp_path / "data-dictionary.csv").open(newline="") as fh:
        entries = list(csv.DictReader(fh))
    assert entries and all(set(e) == set(dictionary.CSV_FIELDS) for e in entries)
    documented = {(e["table"], e["column"]) for e in entries}
    exported_cols = set()
    for name in data:
        with (tmp_path / f"{name}.csv").open(newline="") as fh:
            exported_cols |= {(name, c) for c in next(csv.reader(fh))}
    assert exported_cols == documented
    assert {"options", "derived_label_history", "features"} <= {t for t, _ in documented}
    assert all(e["type"] and e["kind"] and e["meaning"] for e in entries)
    gender = next(e for e in entries if e["column"] == "demographics.gender")
    assert gender["table"] == "participants_wide" and gender["form_name"] == "demographics"
    assert gender["field_type"] == "dropdown" and gender["field_label"] == "Gender"
    assert gender["choices"].startswith("1, Male | 2, Female | ")
    age = next(e for e in entries if e["column"] == "demographics.age")
    assert (age["field_type"], age["min"], age["max"], age["required"]) == ("number", "18",
                                                                            "100", "y")


def test_markdown_dictionary_renders_every_row_with_five_cells(tmp_path, exported):
    from markdown_it import MarkdownIt

    _, data, _ = exported
    writers.write_export(data, tmp_path, "csv", "test_a", False)
    tokens = MarkdownIt("commonmark").enable("table").parse(
        (tmp_path / "data-dictionary.md").read_text())
    counts, cells, rows = [], 0, 0
    for tok in tokens:
        if tok.type == "table_open":
            rows = 0
        elif tok.type == "tr_open":
            cells = 0
        elif tok.type in ("td_open", "th_open"):
            cells += 1
        elif tok.type == "tr_close":
            assert cells == 5
            rows += 1
        elif tok.type == "table_close":
            counts.append(rows - 1)  # minus the header
    expected = [len(tables.columns(name, data)) for name in data]
    assert counts == expected
    assert "active \\| completed" in (tmp_path / "data-dictionary.md").read_text()


def test_times_are_timezone_aware_iso_in_csv_and_timestamps_in_parquet(tmp_path, exported):
    import csv

    import pyarrow.parquet as pq

    _, data, _ = exported
    writers.write_export(data, tmp_path / "csv", "csv", "test_a", False)
    with (tmp_path / "csv" / "sessions.csv").open(newline="") as fh:
        started = [r["started_at"] for r in csv.DictReader(fh)]
    assert started and all(s.endswith("+00:00") and "T" in s for s in started)
    writers.write_export(data, tmp_path / "pq", "parquet", "test_a", False)
    schema = pq.read_schema(tmp_path / "pq" / "timings.parquet")
    kinds = {name: str(schema.field(name).type) for name in schema.names}
    assert kinds["server_time_action"] == kinds["server_time_feedback"] == "timestamp[us, tz=UTC]"
    schema = pq.read_schema(tmp_path / "pq" / "sessions.parquet")
    assert str(schema.field("started_at").type) == "timestamp[us, tz=UTC]"


def test_sessions_carry_label_code_and_the_wide_table_their_answers(exported):
    _, data, _ = exported
    sessions = {s["session_id"]: s for s in data["sessions"]}
    assert all(s["status"] == "completed" and s["completion_code"] for s in sessions.values())
    wide = {w["session_id"]: w for w in data["participants_wide"]}
    assert set(wide) == set(sessions)
    kinds = {(q["survey"], q["question"]): q["type"] for q in data["questions"]}
    for a in data["surveys"]:  # number questions as numbers (issue 21), the rest as given
        number = kinds.get((a["survey"], a["question"])) == "number"
        want = float(a["value"]) if number and a["value"] else a["value"]
        assert wide[a["session_id"]][f"{a['survey']}.{a['question']}"] == want
    one = wide[1]
    assert (one["quiz.attempts"], one["quiz.wrong"]) == (2, 1)  # the bots err once
    assert one["block1.domain"] in ("sandwich", "block_sorting")
    assert one["steps"] == sum(1 for s in data["steps"] if s["session_id"] == 1)
    assert one["block1.feedback"] + one["block2.feedback"] == one["steps"]  # Study A
    accepted = sum(f["accepted"] for f in data["explicit_feedback"] if f["session_id"] == 1)
    assert one["block1.accepted"] + one["block2.accepted"] == accepted
    assert one["block1.final_l2"] >= 0 and one["minutes"] > 0


def test_the_study_file_and_every_question_wording_are_exported(exported):
    from app.study.config import load_study_file
    from tests.conftest import SERVER_STUDIES

    _, data, _ = exported
    cfg, text, digest = load_study_file(SERVER_STUDIES / "test_a.toml")
    (version,) = data["study_versions"]
    assert version["source"] == text and version["content_hash"] == digest
    asked = {(q["survey"], q["question"]): q for q in data["questions"]}
    for f in cfg.demographics + cfg.post_study + cfg.comparison:
        q = next(q for (_, name), q in asked.items() if name == f.name)
        assert (q["wording"], q["type"], q["choices"]) == (f.label, f.type, f.choices)
    (quiz,) = [q for q in data["questions"] if q["survey"] == "quiz"]
    assert (quiz["question"], quiz["wording"], quiz["choices"], quiz["correct"]) == (
        "q1", cfg.quiz[0].question, cfg.quiz[0].choices, cfg.quiz[0].correct)
    assert all(f"{s}.{n}" in data["participants_wide"][0] for s, n in asked if s != "quiz")


def test_an_active_session_idle_past_the_reservation_is_abandoned(exported):
    from datetime import timedelta

    from app.admin.monitor import ABANDONED_AFTER
    from app.db.models import StudySession
    from app.export.tables import sessions_rows

    with exported[2]() as db:
        sess = db.get(StudySession, 2)
        sess.status = "active"
        sess.last_activity = sess.last_activity - ABANDONED_AFTER - timedelta(minutes=1)
        db.flush()
        (row,) = sessions_rows(db, [2])
        db.rollback()
    assert (row["status"], row["stored_status"]) == ("abandoned", "active")


def test_the_export_calls_abandoned_after_the_study_reservation_minutes(exported):
    """The dashboard's rule: a 30-minute reservation makes a 45-minute idle session abandoned
    in the sessions table (the 90-minute default would keep it active)."""
    from datetime import timedelta

    from app.db.base import utcnow
    from app.db.models import StudySession, StudyVersion
    from app.export.tables import sessions_rows

    with exported[2]() as db:
        sess = db.get(StudySession, 2)
        sess.status, sess.last_activity = "active", utcnow() - timedelta(minutes=45)
        db.flush()
        (before,) = sessions_rows(db, [2])
        version = db.get(StudyVersion, sess.study_version_id)
        version.config = {**version.config, "reservation_minutes": 30}
        db.flush()
        (after,) = sessions_rows(db, [2])
        db.rollback()
    assert (before["status"], after["status"]) == ("active", "abandoned")


def test_export_then_evaluate_reproduces_the_live_beliefs_and_labels(exported, tmp_path):
    _, data, _ = exported
    writers.write_export(data, tmp_path, "parquet", "test_a", False)
    traces = traces_from_tables(read_export(tmp_path))
    assert len(traces) == 4  # 2 sessions x 2 tasks
    for trace in traces:
        live = trace.live
        config = LearnerConfig.from_dict(live["config"])
        assert config.implication == live["implication"]
        curve = replay(trace, config)
        assert sorted(live["estimates"]) == list(range(trace.n_steps))
        for n, estimate in live["estimates"].items():
            assert np.allclose(curve.estimates[n], estimate, atol=1e-9), (trace.participant, n)
        last_step = live["refs"][-1][0]  # the derived labels of the block's last update
        stored = {(r["step_id"], r["agent"], r["action_key"]): r["acceptable"]
                  for r in data["derived_labels"] if r["update_step_id"] == last_step}
        recomputed = {(*ref, k): v
                      for ref, lab in zip(live["refs"], curve.labels, strict=True)
                      for k, v in lab.items()}
        assert stored and recomputed == stored


def test_export_on_each_backend_has_utc_times_and_the_wide_table(db_url, tmp_path):
    """SQLite hands back naive times, PostgreSQL aware ones in the connection's zone: both UTC."""
    import warnings
    from datetime import UTC

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    from sqlalchemy import text

    from tests.admin.conftest import admin_app
    from tests.bots import Bot, run_session
    from tests.conftest import make_settings

    with TestClient(admin_app(make_settings(db_url, tmp_path))) as client:
        run_session(client, "test_a", Bot(np.random.default_rng(7)))
        with client.app.state.sessionmaker() as db:
            if db.bind.dialect.name == "postgresql":
                db.execute(text("SET TIME ZONE 'Europe/Berlin'"))
            data = tables.build(db, "test_a")
    (session,) = data["sessions"]
    for name in ("started_at", "last_activity", "completed_at", "consented_at"):
        assert session[name].utcoffset().total_seconds() == 0 and session[name].tzinfo == UTC
    (wide,) = data["participants_wide"]
    assert wide["status"] == "completed" and wide["steps"] == len(data["steps"])
    writers.write_export(data, tmp_path / "out", "parquet", "test_a", False)
    back = read_export(tmp_path / "out")
    assert back["sessions"][0]["started_at"] == session["started_at"]


def test_episodes_and_the_manifest_record_the_domains_fingerprints(exported, tmp_path, capsys):
    from dataclasses import replace

    from app.commands.evaluate import _warn_fingerprints
    from app.domains import get_plugin, use_registry
    from app.domains.fingerprint import fingerprint
    from app.domains.registry import Registration, Registry
    from app.export.study import export_study

    _, data, sessionmaker = exported
    installed = {d: fingerprint(get_plugin(d)) for d in ("sandwich", "block_sorting")}
    assert {r["domain"]: r["domain_fingerprint"] for r in data["episodes"]} == installed
    with sessionmaker() as db:
        export_study(db, "test_a", tmp_path / "out", "csv")
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["domains"] == {d: [f] for d, f in installed.items()}
    args = argparse.Namespace(export=tmp_path / "out", study=None, url=None)
    _warn_fingerprints(args)
    assert capsys.readouterr().err == ""  # the installed domains are the recorded ones
    global CHANGED
    plugin = get_plugin("sandwich")
    CHANGED = replace(plugin, words=replace(plugin.words, preference_heading="changed"))
    previous = use_registry(Registry([
        Registration("sandwich", f"{__name__}:CHANGED", "implied-study", "0.1.0"),
        Registration("block_sorting", "app.domains.paper:BLOCK_SORTING", "implied-study",
                     "0.1.0")]))
    try:
        _warn_fingerprints(args)
    finally:
        use_registry(previous)
    err = capsys.readouterr().err
    assert "evaluate: warning: domain 'sandwich' differs from the one the data were recorded " \
           "with (words: recorded" in err and "block_sorting" not in err


CHANGED = None
