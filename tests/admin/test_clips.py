"""The admin session page and the replay play the participant's clips (regenerated from the
stored states); ``implied render-clip`` writes the same clip to a file."""

from __future__ import annotations

import re

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import models as m
from tests.admin.conftest import login, run_bot, session_id_of

W, H = 160, 120


@pytest.fixture
def app_settings(db_url, tmp_path):
    """Small pictures: the clips are rendered in-process when first asked for."""
    from tests.conftest import make_settings

    return make_settings(db_url, tmp_path, render_width=W, render_height=H)


@pytest.fixture
def gl():
    from app.render.probe import render_status

    if render_status() != "ok":
        pytest.skip(f"no GL backend: {render_status()}")


def test_session_page_and_replay_play_the_stored_steps(client, gl, tmp_path):
    from app.cli import main
    from app.render.clip import clip_format, decode_frames

    record = run_bot(client)
    sid = session_id_of(client, record.token)
    login(client)
    page = client.get(f"/admin/sessions/{sid}")
    assert page.status_code == 200 and "<video" in page.text
    assert f"/admin/sessions/{sid}/replay" in page.text
    replay = client.get(f"/admin/sessions/{sid}/replay")
    with client.app.state.sessionmaker() as db:
        n_steps = db.scalar(select(func.count()).select_from(m.Step)
                            .where(m.Step.session_id == sid))
        first = db.scalars(select(m.Step).where(m.Step.session_id == sid)
                           .order_by(m.Step.id)).first()
    assert record.token not in replay.text and record.token not in page.text
    clips = re.findall(r'src="(/admin/sessions/\d+/clip/[^"]+)"', replay.text)
    assert replay.status_code == 200 and len(clips) == n_steps
    assert clips[0].endswith(f"/clip/{first.render_ref}.{clip_format()}")
    served = client.get(clips[0])
    assert served.status_code == 200 and len(decode_frames(served.content)) >= 18

    out = tmp_path / "step1.mp4" if clip_format() == "mp4" else tmp_path / "step1.webp"
    code = main(["render-clip", "--session", str(sid), "--step", "1", "--out", str(out),
                 "--size", f"{W}x{H}", "--url", client.app.state.settings.database_url])
    # the same clip: the same frames up to the codec's loss (the server may encode a clip in parts
    # over its render workers and remux them, the CLI encodes it whole: the bytes then differ)
    assert code == 0
    written, shown = decode_frames(out.read_bytes()), decode_frames(served.content)
    assert len(written) == len(shown)
    for a, b in zip(written, shown, strict=True):  # measured ~0.03; two frames apart: ~8
        assert np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)).mean() < 0.5
    assert client.get(f"/admin/sessions/{sid + 999}/replay").status_code == 404


def test_render_clip_refuses_what_it_cannot_do(client, tmp_path, capsys):
    from app.cli import main

    record = run_bot(client)
    sid = session_id_of(client, record.token)
    url = client.app.state.settings.database_url
    assert main(["render-clip", "--session", str(sid), "--step", "999", "--out",
                 str(tmp_path / "x.mp4"), "--url", url]) == 2
    assert "has no step 999; steps: 1.." in capsys.readouterr().err
    assert main(["render-clip", "--session", str(sid), "--step", "1", "--out",
                 str(tmp_path / "x.gif"), "--url", url]) == 2
    assert "expected a .mp4 or .webp" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render-clip", "--session", str(sid), "--step", "1", "--out", "x.mp4",
              "--size", "big"])
    assert not (tmp_path / "x.mp4").exists()


def test_render_clip_warns_when_the_installed_domain_is_not_the_recorded_one(capsys):
    from app.commands.render_clip import _warn_fingerprint
    from app.domains import get_plugin
    from app.domains.fingerprint import fingerprint

    recorded = dict(fingerprint(get_plugin("block_sorting")))
    _warn_fingerprint("block_sorting", recorded)
    _warn_fingerprint("block_sorting", None)  # recorded before fingerprints: nothing to say
    assert capsys.readouterr().err == ""
    _warn_fingerprint("block_sorting", {**recorded, "scene": "0000"})
    assert "render-clip: warning: domain 'block_sorting' differs from the one the data were " \
           "recorded with (scene: recorded '0000'" in capsys.readouterr().err
