"""A POST builds its page once (a stale one none), the feasible actions of a step are asked of the
domain's rules once per state and agent, and the step's clip reaches the prefetch from the
submission itself: counted over a whole session through the HTML forms."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from sqlalchemy import select

from app.db.models import Episode, Step
from app.domains import feasible as feasible_memo
from app.domains import get_domain
from app.study import current
from app.study.images import clip_step
from app.study.refs import render_ref
from app.study.sessions import session_by_token
from app.web import pages
from tests.web.htmlform import parse_form
from tests.web.test_sessions import start


@pytest.fixture
def counted(monkeypatch):
    """Counters of page builds (by kind) and of the rules' feasible-action answers."""
    builds: Counter = Counter()
    asked: Counter = Counter()
    build = current.page_of

    def page_of(view):
        builds[view.sess.page_kind] += 1
        return build(view)

    monkeypatch.setattr(current, "page_of", page_of)
    feasible_memo._memo.cache_clear()  # another test's states must not hide a call
    for name in ("sandwich", "block_sorting"):
        rules = type(get_domain(name))
        ask = rules.feasible_actions

        def feasible_actions(self, state, agent, _ask=ask):
            asked[(self.NAME, state, agent)] += 1
            return _ask(self, state, agent)

        monkeypatch.setattr(rules, "feasible_actions", feasible_actions)
    return builds, asked


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_a_post_builds_its_page_once_and_a_step_asks_the_rules_once(app_client, counted,
                                                                    monkeypatch):
    builds, asked = counted
    clips: list = []
    monkeypatch.setattr(pages, "prefetch_clip", lambda app, clip: clips.append(clip))
    rng = np.random.default_rng(3)
    url, html = start(app_client, "test_a")
    token = url.rsplit("/", 1)[-1]
    posts = steps = 0
    while 'id="completion-code"' not in html:
        form = parse_form(html)
        data = form.fill(rng)
        builds.clear()
        response = app_client.post(form.action, data=data, follow_redirects=False)
        assert response.status_code == 303, response.text[:500]
        assert sum(builds.values()) == 1, (data["kind"], dict(builds))  # the POST's page, once
        posts += 1
        if data["kind"] == "action":
            steps += 1
            assert clips[-1] is not None and clips[-1] == _stored_clip(app_client, token)
        else:
            assert clips[-1] is None
        builds.clear()
        replay = app_client.post(form.action, data=data, follow_redirects=False)
        assert replay.status_code == 303 and sum(builds.values()) == 0  # stale: nothing built
        html = app_client.get(url).text
    assert posts > 20 and steps > 5
    assert asked and max(asked.values()) == 1, [(d, a, n) for (d, _, a), n in asked.items()
                                               if n > 1]
    with app_client.app.state.sessionmaker() as db:  # every step's state was asked, once
        sess = session_by_token(db, token)
        rows = db.execute(select(Episode.domain, Step.state_before).join(
            Step, Step.episode_id == Episode.id).where(Step.session_id == sess.id)).all()
    assert len(rows) == steps
    for domain, before in rows:
        dom = get_domain(domain)
        state = dom.state_from_dict(before)
        assert [asked[(dom.NAME, state, agent)] for agent in ("human", "robot")] == [1, 1]


def _stored_clip(client, token: str):
    """What the clip request reads for the session's pending step (after the commit)."""
    with client.app.state.sessionmaker() as db:
        pending = session_by_token(db, token).pending
        ref = render_ref(pending["episode_id"], pending["t"] + 1)
        db.rollback()
        return clip_step(db, token, ref)
