"""The dashboard export is a background job: one at a time, a dead one is failed, files in var/."""

from __future__ import annotations

from datetime import timedelta

from app.db.base import utcnow
from app.db.models import ExportJob
from app.export import jobs
from tests.admin.conftest import csrf_of, finished_export, login, run_bot


def test_a_second_export_is_refused_while_one_is_active(client):
    with client.app.state.sessionmaker() as db:
        first, created = jobs.request_job(db, "test_a", "csv", {}, "alice")
        second, again = jobs.request_job(db, "test_a", "jsonl", {}, "bob")
        assert created and not again and second.id == first.id
    login(client)
    response = client.post("/admin/studies/test_a/export",
                           data={"format": "csv", "csrf_token": csrf_of(client)})
    assert response.status_code == 409
    assert f"Export #{first.id} is still queued" in response.text
    with client.app.state.sessionmaker() as db:
        assert db.query(ExportJob).count() == 1  # nothing doubled


def test_a_job_without_heartbeat_is_failed_and_frees_the_slot(client):
    with client.app.state.sessionmaker() as db:
        stale, _ = jobs.request_job(db, "test_a", "csv", {}, "alice")
        stale.created_at = utcnow() - jobs.STALE_AFTER - timedelta(seconds=1)
        db.commit()
        fresh, created = jobs.request_job(db, "test_a", "csv", {}, "alice")
        db.refresh(stale)
        assert created and fresh.id != stale.id
        assert stale.status == "failed" and stale.slot is None and "no progress" in stale.error


def test_the_job_writes_its_zip_under_var_and_reports_progress(client, app_settings):
    run_bot(client)
    login(client)
    response = client.post("/admin/studies/test_a/export",
                           data={"format": "parquet", "derived": "all",
                                 "csrf_token": csrf_of(client)}, follow_redirects=False)
    body = finished_export(client, response)
    with client.app.state.sessionmaker() as db:
        job = db.query(ExportJob).one()
        assert job.status == "done" and job.slot is None and job.options["derived"] == "all"
        assert job.progress["tables"]["steps"] > 0
        path = app_settings.var_dir / job.path
        assert path.is_file() and path.read_bytes() == body
        assert path.parent == jobs.job_dir(app_settings.var_dir, job.id)
    assert client.get(f"/admin/exports/{job.id + 1}").status_code == 404
    bad = client.post("/admin/studies/test_a/export",
                      data={"format": "csv", "derived": "some", "csrf_token": csrf_of(client)})
    assert bad.status_code == 422 and "valid: final, all" in bad.text
