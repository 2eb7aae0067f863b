"""Export tables round-trip through every format; export -> evaluate reproduces the live run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.evaluation.curves import replay
from app.export import dictionary, tables, writers
from app.export.reader import read_export, traces_from_tables
from app.learning.learner import LearnerConfig
from tests.export.conftest import bot_study


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Two bot sessions of the test Study A and their tables (one DB for the module)."""
    tmp = tmp_path_factory.mktemp("export")
    with (bot_study(tmp, (1, 2)) as (_, client, records),
          client.app.state.sessionmaker() as db):
        yield records, tables.build(db, "test_a")


def test_every_table_has_rows_and_its_documented_columns(exported):
    _, data = exported
    assert set(data) == set(tables.TABLES)
    for name, rows in data.items():
        cols = [c.name for c in tables.TABLES[name][0]]
        assert rows, name
        assert all(list(r) == cols for r in rows), name
    assert len(data["sessions"]) == 2
    offered = {(r["step_id"], r["agent"]) for r in data["actions_offered"] if r["chosen"]}
    assert len(offered) == 2 * len(data["steps"])  # each agent chose one offered action
    assert len(data["choices"]) == 2 * len(data["steps"])
    assert len(data["explicit_feedback"]) == len(data["steps"])  # Study A: always feedback


def test_what_a_bot_submitted_is_in_the_export(exported):
    records, data = exported
    labels = {(r["step_id"], r["agent"], r["action_key"]): r["accepted"] for r in data["labels"]}
    submitted = [s.payload for rec in records for s in rec.of_kind("feedback")]
    given = sum(len(p["robot_labels"]) + len(p["human_labels"]) for p in submitted)
    assert given == len(labels) > 0
    answers = [s.payload["action"] for rec in records for s in rec.of_kind("action")]
    assert sorted(answers) == sorted(r["human_action"] for r in data["steps"])


@pytest.mark.parametrize("fmt", writers.FORMATS)
def test_each_format_reads_back_to_the_same_tables(exported, fmt, tmp_path):
    _, data = exported
    writers.write_export(data, tmp_path, fmt, "test_a", False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["tables"] == {k: len(v) for k, v in data.items()}
    back = read_export(tmp_path)
    for name, rows in data.items():
        assert back[name] == json.loads(json.dumps(rows)), (fmt, name)


def test_data_dictionary_documents_every_column_with_type_and_meaning(tmp_path, exported):
    _, data = exported
    writers.write_export(data, tmp_path, "csv", "test_a", False)
    text = (tmp_path / "data-dictionary.md").read_text()
    for name, (cols, _, _) in tables.TABLES.items():
        assert f"## {name}" in text
        for c in cols:
            assert f"| `{c.name}` | {dictionary.column_type(c)} |" in text
    assert "INTEGER" in text and "ISO 8601 UTC" in text


def test_export_then_evaluate_reproduces_the_live_beliefs_and_labels(exported, tmp_path):
    _, data = exported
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
        stored = {(r["step_id"], r["agent"], r["action_key"]): r["accepted"]
                  for r in data["derived_labels"] if r["update_step_id"] == last_step}
        recomputed = {(*ref, k): v
                      for ref, lab in zip(live["refs"], curve.labels, strict=True)
                      for k, v in lab.items()}
        assert stored and recomputed == stored
