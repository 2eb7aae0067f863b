"""A study file's mistake is one sentence with the file, line and key (issue 21 item 6)."""

from __future__ import annotations

import pytest

from app.study.config import parse_study
from app.study.file_errors import StudyFileError
from tests.conftest import SERVER_STUDIES

SOURCE = (SERVER_STUDIES / "test_a.toml").read_text()


def _line(text: str, start: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


def _message(text: str) -> str:
    with pytest.raises(StudyFileError) as error:
        parse_study(text, "studies/mine.toml")
    message = str(error.value)
    assert "\n" not in message  # one line, never a traceback or pydantic's listing
    return message


def test_a_misspelt_key_names_file_line_and_the_key_it_meant():
    text = SOURCE.replace("max_steps =", "max_step =", 1)
    assert _message(text) == (
        f"studies/mine.toml, line {_line(text, 'max_step =')}, key max_step: 'max_step' is not "
        "a setting here; did you mean 'max_steps'?")


def test_a_bad_value_inside_an_array_of_tables_names_which_one():
    first, second = (i for i, line in enumerate(SOURCE.splitlines()) if line.startswith("episodes"))
    lines = SOURCE.splitlines()
    lines[second] = "episodes = 0"
    text = "\n".join(lines)
    message = _message(text)
    assert first < second
    assert message.startswith(f"studies/mine.toml, line {second + 1}, key tasks[2].episodes: ")
    assert "greater than or equal to 1 (got 0)" in message


def test_a_toml_syntax_error_says_where():
    assert _message("id = [").startswith("studies/mine.toml: not valid TOML: ")


def test_a_server_factory_stops_with_one_line(tmp_path, capsys):
    from app.main import _exit_on_bad_study_files

    path = tmp_path / "mine.toml"
    path.write_text(SOURCE.replace("design =", "desing =", 1))
    with pytest.raises(SystemExit) as stop:
        _exit_on_bad_study_files([SERVER_STUDIES / "test_a.toml", path])
    assert stop.value.code == 4
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"implied: study file refused: {path}, line ")
    assert "did you mean 'design'?" in line
