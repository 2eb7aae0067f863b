"""Tasks are keyed by task (issue 22): one study may play one domain twice, with its own title
and options each; two tasks of one domain without ids are refused."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from app.study.config import parse_study
from tests.bots import Bot, run_session, start, submit
from tests.conftest import TestClient, make_settings

BASE = (Path(__file__).parent / "studies" / "test_a.toml").read_text()
TASKS = '''
[[tasks]]
domain = "block_sorting"
id = "colours"
title = "Sorting by colour"
episodes = 1
initial_states = ["1", "2"]
options = ["A", "B"]

[[tasks]]
domain = "block_sorting"
id = "shapes"
title = "Sorting by shape"
episodes = 1
initial_states = ["3", "4"]
options = ["C", "D"]
'''


def _study(tmp_path: Path, tasks: str) -> Path:
    text = re.sub(r"\[\[tasks\]\].*?(?=\n# The appendix|\n\[learning\])", "", BASE, flags=re.S)
    text = text.replace('id = "test_a"', 'id = "twice"') + tasks
    path = tmp_path / "twice.toml"
    path.write_text(text)
    return path


def test_two_tasks_without_ids_on_one_domain_are_refused(tmp_path):
    text = _study(tmp_path, TASKS.replace('id = "colours"\n', "").replace(
        'id = "shapes"\n', "")).read_text()
    with pytest.raises(ValueError, match=r"tasks \['block_sorting'\] appear twice"):
        parse_study(text)


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_one_domain_twice_with_its_own_title_and_options(db_url, tmp_path):
    from app.main import create_app

    settings = make_settings(db_url, tmp_path, studies=[_study(tmp_path, TASKS)])
    with TestClient(create_app(settings)) as client:
        record = run_session(client, "twice", Bot(np.random.default_rng(3)))
        token, page = start(client, "twice")
        bot = Bot(np.random.default_rng(4))
        while page["kind"] != "preference":
            page = submit(client, token, page, bot.answer(page)).json()
        offered = [o["key"] for o in page["context"]["options"]]
        other = next(k for k in "ABCD" if k not in offered)
        refused = submit(client, token, page, {"option": other})
        assert refused.status_code == 422 and f"choose one of {offered}" in refused.text
    offered = [[o["key"] for o in s.context["options"]] for s in record.of_kind("preference")]
    assert sorted(offered) == [["A", "B"], ["C", "D"]]
    titles = {s.context["panel"]["title"] for s in record.of_kind("action")}
    assert titles == {"Sorting by colour", "Sorting by shape"}
    for sub in record.of_kind("action"):  # each task's panel shows an option it offered
        key = sub.context["panel"]["preference"]["key"]
        assert key in ("A", "B") if sub.context["panel"]["title"] == "Sorting by colour" \
            else key in ("C", "D")
