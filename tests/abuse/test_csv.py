"""Every CSV the platform writes neutralises spreadsheet formulas in every text column."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

from sqlalchemy import select

from app.export import csvsafe
from app.export.dictionary import column_kind
from app.export.reader import read_export
from app.export.tables import TABLES, columns
from app.export.writers import write_export
from tests.admin.conftest import csrf_of, login, session_id_of
from tests.bots import start

PAYLOADS = ['=HYPERLINK("http://x","y")', "+1+2", "-2+3", "@SUM(A1)", "\tTAB", "\rCR", "'=quoted",
            "plain"]
APP = Path(__file__).resolve().parents[2] / "app"


def _cells(text: str) -> list[str]:
    return [cell for row in csv.reader(io.StringIO(text, newline="")) for cell in row]


def _assert_inert(text: str) -> None:
    live = [c for c in _cells(text) if c.startswith(csvsafe.TRIGGERS)]
    assert not live, f"cells a spreadsheet would run: {live[:5]}"


def test_no_module_but_csvsafe_builds_a_csv_writer():
    pattern = re.compile(r"csv\.(writer|DictWriter)\(")
    found = [str(p.relative_to(APP)) for p in APP.rglob("*.py")
             if p.name != "csvsafe.py" and pattern.search(p.read_text())]
    assert not found, f"CSV written without app.export.csvsafe: {found}"


def test_every_text_column_of_every_export_table_is_inert_and_restorable(tmp_path):
    names = [n for n in (*TABLES, "recruitment", "payments") if n != "participants_wide"]
    data: dict[str, list[dict]] = {}
    covered = 0
    for name in names:
        kinds = {c.name: column_kind(c) for c in columns(name)}
        text = [c for c, k in kinds.items() if k in ("str", "json")]
        covered += len(text)
        data[name] = [{c: payload for c in text} for payload in PAYLOADS]
        data[name].append({c: -1 for c, k in kinds.items() if k == "json"})  # a JSON number
    assert covered > 20
    write_export(data, tmp_path / "out", "csv", "s", False)
    for path in sorted((tmp_path / "out").glob("*.csv")):
        _assert_inert(path.read_text())
    back = read_export(tmp_path / "out")
    for name in names:
        assert back[name][:len(PAYLOADS)] == [
            {**{c: None for c in back[name][0]}, **row} for row in data[name][:len(PAYLOADS)]
        ], name


def test_audit_payments_and_data_csv_are_inert(client):
    from app.db.models import Participant, RecruitmentId

    login(client, "=HYPERLINK(\"http://evil\",\"x\")", "wrong")  # a failed login's username
    token, _ = start(client, "test_a", label="@SUM(1+1)")
    session_id_of(client, token)
    with client.app.state.sessionmaker() as db:
        participant = db.scalar(select(Participant.id).where(Participant.label == "@SUM(1+1)"))
        db.add(RecruitmentId(participant_id=participant, name="PROLIFIC_PID", value="-1+cmd"))
        db.commit()
    assert login(client, "alice").status_code == 303
    token = csrf_of(client)
    audit = client.post("/admin/audit/export", data={"csrf_token": token, "format": "csv"})
    assert audit.status_code == 200 and "'=HYPERLINK" in audit.text
    payments = client.post("/admin/studies/test_a/payments", data={"csrf_token": token})
    assert payments.status_code == 200 and "'-1+cmd" in payments.text
    data = client.get("/admin/studies/test_a/data.csv")
    assert data.status_code == 200
    for text in (audit.text, payments.text, data.text):
        _assert_inert(text)


def test_database_key_and_export_zip_are_private_and_var_dir_holds_the_default_db(
        tmp_path, monkeypatch):
    import stat

    monkeypatch.delenv("IMPLIED_DATABASE_URL", raising=False)
    from app.config import Settings
    from app.db.engine import make_engine
    from app.export.writers import zip_to

    def mode(path: Path) -> int:
        return stat.S_IMODE(path.stat().st_mode)

    settings = Settings(_env_file=None, var_dir=tmp_path / "var")
    assert settings.database_url == f"sqlite:///{tmp_path / 'var' / 'implied.sqlite'}"
    settings.resolved_secret_key()
    engine = make_engine(settings.database_url)
    with engine.begin() as conn:
        conn.exec_driver_sql("CREATE TABLE t (x)")
    engine.dispose()
    var = tmp_path / "var"
    assert mode(var) == 0o700
    assert mode(var / "secret_key") == 0o600 and mode(var / "implied.sqlite") == 0o600
    (tmp_path / "files").mkdir()
    (tmp_path / "files" / "a.csv").write_text("x\n")
    assert mode(zip_to(tmp_path / "files", var / "e.zip")) == 0o600
