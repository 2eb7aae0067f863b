"""`implied new-domain` writes a package that passes the conformance kit as generated."""

from __future__ import annotations

import sys
import tomllib

import pytest

from app.cli import main
from app.conformance import domain_checks
from app.domains import get_plugin


def test_the_generated_package_passes_the_checks(tmp_path, monkeypatch, capsys):
    out = tmp_path / "pantry"
    assert main(["new-domain", "pantry", "--out", str(out)]) == 0
    assert "implied check-domain pantry --render --clips --bots 2" in capsys.readouterr().out
    project = tomllib.loads((out / "pyproject.toml").read_text())
    assert project["project"]["entry-points"]["implied_study.domains"] == {
        "pantry": "implied_pantry:PLUGIN"}
    assert "<rig " in (out / "implied_pantry" / "scene.xml").read_text()
    assert "<body name=\"robot_arm\"" not in (out / "implied_pantry" / "scene.xml").read_text()
    assert (out / "studies" / "pantry.toml").is_file() and (out / "tests" / "test_domain.py")
    monkeypatch.syspath_prepend(str(out))
    try:
        # a pilot (not installed); the learner, scene and bots groups run on the example itself
        for test_id, check in domain_checks("implied_pantry:PLUGIN"):
            assert test_id.startswith("pantry-")
            check()
        assert get_plugin("implied_pantry:PLUGIN").distribution == ""  # recorded as unpackaged
    finally:
        for name in [m for m in sys.modules if m.startswith("implied_pantry")]:
            del sys.modules[name]


def test_bad_names_and_used_directories_are_refused(tmp_path, capsys):
    assert main(["new-domain", "Pantry!", "--out", str(tmp_path / "x")]) == 2
    assert "lower-case letters" in capsys.readouterr().err
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "f").write_text("")
    assert main(["new-domain", "pantry", "--out", str(tmp_path / "used")]) == 2
    assert "not empty" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["new-domain", "pantry"])  # --out is required
