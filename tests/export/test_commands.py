"""The CLI: create-admin, export, evaluate (from the export directory and from the database)."""

from __future__ import annotations

import io
import json

import pytest

from app.cli import main
from tests.export.conftest import bot_study


@pytest.fixture(scope="module")
def study_db(tmp_path_factory):
    """Three bot participants of the test Study A in a SQLite file."""
    with bot_study(tmp_path_factory.mktemp("cli"), (1, 2, 3)) as (url, _, _):
        pass
    return url


def test_create_admin_reads_the_password_from_stdin(study_db, monkeypatch, capsys):
    from sqlalchemy import create_engine, select
    from sqlalchemy.orm import Session

    from app.admin.auth import authenticate
    from app.db.admin_models import AuditEntry

    monkeypatch.setattr("sys.stdin", io.StringIO("s3cret-passphrase\n"))
    assert main(["create-admin", "--username", "bob", "--role", "experimenter",
                 "--password-stdin", "--url", study_db]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["create-admin", "--username", "x", "--password-stdin", "--url", study_db]) == 2
    with Session(create_engine(study_db)) as db:
        user = authenticate(db, "bob", "s3cret-passphrase")
        assert user is not None and user.role == "experimenter"
        assert user.password_hash.startswith("$argon2id$")
        assert authenticate(db, "bob", "wrong") is None
        assert db.scalars(select(AuditEntry.action)).all()[-1] == "create_admin"


@pytest.mark.slow  # a minute or more on 2 cores: out of the fast tier
def test_export_then_evaluate_writes_the_report(study_db, tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", "--study", "test_a", "--format", "csv", "--out", str(out),
                 "--url", study_db]) == 0
    assert (out / "data-dictionary.md").exists() and (out / "labels.csv").exists()
    # issue 20: the CLI's export folder 0700 and its files 0600, like the server's zips
    assert out.stat().st_mode & 0o777 == 0o700
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert modes and set(modes.values()) == {0o600}, modes
    assert main(["export", "--study", "nope", "--out", str(out), "--url", study_db]) == 2
    report = tmp_path / "report"
    args = ["evaluate", "--export", str(out), "--methods", "fixed,implied,human",
            "--out", str(report), "--variants", "both", "--taus", "0.5", "--n-jobs", "1",
            "--quiet", "--set", "max_iteration=30"]
    assert main(args) == 0
    data = json.loads((report / "report.json").read_text())
    assert set(data["eval_steps"]) == {"sandwich", "block_sorting"}
    assert data["base_config"]["max_iteration"] == 30
    assert data["tables"]["both"]["sandwich"]["rows"]["human"]["f1"]["mean"] == 1.0
    assert (report / "plots" / "f1_sandwich_both.svg").stat().st_size > 1000
    html = (report / "report.html").read_text()
    assert "Section 3: the study" in html and "Section 5.1" in html
    assert "block_sorting (step" in html and "N = 3 participants" in html
    assert "sandwich: N = 3" in html and "No session was left out." in html
    (version,) = data["cohort"]["versions"]  # one study version, stated with its hashes
    assert version["sessions"] == 3 and not data["cohort"]["pooled_versions"]
    assert f"<code>{version['content_hash']}</code>" in html
    for name in ("LLM-HB", "IMPLIED-KNN"):  # methods not run are named with the reason
        assert f"<tr><td>{name}</td><td class=\"text\">not" in html
    assert data["skipped"]["llm"].startswith("not run: the LLM baselines need")
    live = data["live"]["tasks"]["sandwich"]
    assert sum(c["n"] for c in live["conditions"].values()) == 3
    assert {c["implication"] for c in live["conditions"].values()} <= {"fixed", "human"}
    from app.evaluation.report import _num

    for test in data["live"]["tests"].values():  # the paper's LME, coefficient and SE shown
        assert test["contrasts"] and test["fit"]["n_groups"] == 3
        for term, c in test["contrasts"].items():
            assert f"<td>{term}</td><td>{_num(c['coef'])}</td><td>{_num(c['se'])}</td>" in html
    assert (report / "plots" / "live_l2_sandwich.svg").stat().st_size > 1000
    db_report = tmp_path / "db_report"
    args[2:3] = []  # same run from the database
    args[1:2] = ["--study", "test_a", "--url", study_db]
    args[args.index(str(report))] = str(db_report)
    assert main(args) == 0
    again = json.loads((db_report / "report.json").read_text())
    assert again["tables"] == data["tables"]  # export -> evaluate == live data -> evaluate


@pytest.mark.slow  # a minute or more on 2 cores: out of the fast tier
def test_evaluate_targets_out_is_a_targets_file_calibrate_accepts(study_db, tmp_path, capsys):
    """Issue 25: a lab's pilot (here the bot study) -> `evaluate --targets-out F` -> a tiny
    `bench/calibrate.py --targets F` fit of the mixture judge to it."""
    import importlib.util
    from pathlib import Path

    targets = tmp_path / "pilot" / "targets.json"
    report = tmp_path / "report"
    assert main(["evaluate", "--study", "test_a", "--url", study_db, "--methods", "fixed,human",
                 "--out", str(report), "--variants", "both", "--taus", "0.5", "--n-jobs", "1",
                 "--quiet", "--set", "max_iteration=20", "--targets-out", str(targets)]) == 0
    written = json.loads(targets.read_text())
    section3 = json.loads((report / "report.json").read_text())["inconsistency"]
    assert written["format"] == "implied-calibration-targets/1"
    for task in ("sandwich", "block_sorting"):
        mine = written["domains"][task]
        assert written["participants"][task] == 3
        assert mine["timestep_inconsistency"] == pytest.approx(
            section3[task]["both"]["timestep"]["mean"], abs=1e-4)  # the report's sec. 3 figure
        assert mine["label_inconsistency"] == pytest.approx(
            section3[task]["both"]["label"]["mean"], abs=1e-4)
        assert 0.0 <= mine["robot_rejection_rate"] <= 1.0
    path = Path(__file__).resolve().parents[2] / "bench" / "calibrate.py"
    spec = importlib.util.spec_from_file_location("calibrate_bench", path)
    calibrate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(calibrate)
    capsys.readouterr()
    assert calibrate.main(["--domains", "sandwich", "--targets", str(targets), "--human-model",
                           "mixture", "--seeds", "101", "--participants", "2", "--rounds", "1",
                           "--replicates", "2", "--restarts", "0", "--holdout", ""]) == 0
    out = capsys.readouterr().out
    assert "sandwich round 1" in out and "mixture presets" in out and "'rho_a'" in out
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"domains": {"sandwich": {"l2": 0.3}}}))
    with pytest.raises(SystemExit):
        calibrate.main(["--domains", "sandwich", "--targets", str(bad)])
    assert "unknown statistic(s) ['l2']" in capsys.readouterr().err
