"""The sessions table shows PROLIFIC_PID (admins only, issue 20) and completion code and is
searchable by them; the identified export and the payments CSV are for admins only."""

from __future__ import annotations

import io
import zipfile

import numpy as np

from tests.admin.conftest import csrf_of, finished_export, login, session_id_of
from tests.bots import Bot, run_session

PIDS = ("5fAAAA000000000000000001", "5fBBBB000000000000000002")


def test_sessions_table_shows_and_finds_pid_and_code_and_identified_data_is_for_admins(client):
    records = [run_session(client, "test_a", Bot(np.random.default_rng(i)),
                           {"PROLIFIC_PID": pid}) for i, pid in enumerate(PIDS)]
    codes = [r.final["context"]["completion_code"] for r in records]
    login(client, "eve")
    table = client.get("/admin/studies/test_a").text
    assert not any(pid in table for pid in PIDS) and all(code in table for code in codes)
    assert "Sessions (0)" in client.get("/admin/studies/test_a", params={"q": PIDS[1][:10]}).text
    by_code = client.get("/admin/studies/test_a/sessions", params={"q": codes[0].lower()}).text
    assert codes[0] in by_code and codes[1] not in by_code
    assert 'name="identified"' not in table and "/payments" not in table

    token = csrf_of(client)
    refused = client.post("/admin/studies/test_a/export",
                          data={"csrf_token": token, "identified": "true"})
    assert refused.status_code == 403
    assert client.post("/admin/studies/test_a/payments", data={"csrf_token": token}
                       ).status_code == 403
    plain = finished_export(client, client.post("/admin/studies/test_a/export",
                                                data={"csrf_token": token},
                                                follow_redirects=False))
    with zipfile.ZipFile(io.BytesIO(plain)) as zf:
        for name in zf.namelist():
            assert not any(pid.encode() in zf.read(name) for pid in PIDS), name

    client.cookies.clear()
    login(client, "alice")
    token = csrf_of(client)
    assert 'name="identified"' in client.get("/admin/studies/test_a").text
    assert all(pid in client.get("/admin/studies/test_a").text for pid in PIDS)
    found = client.get("/admin/studies/test_a", params={"q": PIDS[1][:10]}).text
    assert PIDS[1] in found and PIDS[0] not in found and "Sessions (1)" in found
    full = finished_export(client, client.post("/admin/studies/test_a/export",
                                               data={"csrf_token": token, "identified": "true"},
                                               follow_redirects=False))
    with zipfile.ZipFile(io.BytesIO(full)) as zf:
        recruitment = zf.read("recruitment.csv").decode()
    assert all(pid in recruitment for pid in PIDS)
    pay = client.post("/admin/studies/test_a/payments", data={"csrf_token": token})
    assert pay.status_code == 200 and pay.headers["content-type"].startswith("text/csv")
    lines = pay.text.splitlines()
    assert lines[0] == "PROLIFIC_PID,session_id,status,completion_code,excluded," \
                       "exclusion_reason,exclusion_note,decision,started_at,finished_at," \
                       "minutes,bonus,currency"
    assert len(lines) == 3 and all(pid in pay.text for pid in PIDS)


def test_payments_button_offers_the_prolific_lists_to_admins_only(client):
    records = [run_session(client, "test_a", Bot(np.random.default_rng(i)),
                           {"PROLIFIC_PID": pid}) for i, pid in enumerate(PIDS)]
    sid = session_id_of(client, records[1].token)
    login(client, "eve")
    token = csrf_of(client)
    assert client.post("/admin/studies/test_a/payments",
                       data={"csrf_token": token, "list": "approve"}).status_code == 403
    client.cookies.clear()
    login(client, "alice")
    token = csrf_of(client)
    study = client.get("/admin/studies/test_a").text
    assert all(f'<option value="{v}">' in study for v in ("csv", "approve", "review", "bonus"))
    client.post(f"/admin/sessions/{sid}/exclude",
                data={"csrf_token": token, "reason": "inattentive", "note": "straight-lined"})

    def download(name: str):
        return client.post("/admin/studies/test_a/payments", data={"csrf_token": token,
                                                                    "list": name})

    approve, review = download("approve"), download("review")
    assert approve.status_code == 200 and approve.text == f"{PIDS[0]}\n"
    assert 'filename="test_a-prolific-approve.txt"' in approve.headers["content-disposition"]
    assert review.text == f"{PIDS[1]}\n"
    bonus = download("bonus")
    assert bonus.status_code == 200 and PIDS[1] not in bonus.text
    assert all(line.startswith(f"{PIDS[0]},") for line in bonus.text.splitlines())
    bad = download("reject")
    assert bad.status_code == 422 and "approve" in bad.text
