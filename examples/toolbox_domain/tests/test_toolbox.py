"""The lab's own CI: the platform's conformance kit on this package's domain (app.conformance)."""

from pathlib import Path

from app.conformance import check_domain, parametrize_with_checks
from app.study.config import check_study, load_study_file


@parametrize_with_checks(["toolbox"])
def test_toolbox(check):
    check()


def test_the_scene_and_clips_pass():
    report = check_domain("toolbox", render=True, clips=True)
    assert report.ok, report.text()


def test_the_study_file_loads():
    config = load_study_file(Path(__file__).parents[1] / "studies" / "toolbox.toml")[0]
    check_study(config)
