"""Checks of the learner on a short simulated history and of a throwaway study walked by bots."""

from __future__ import annotations

import argparse
import math
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

from app.config import Settings
from app.conformance.report import SKIP, Finding
from app.conformance.rules import _finding
from app.db.schema import upgrade
from app.domains.plugin import DomainPlugin

__all__ = ["check_flow", "check_learner", "study_toml"]

METHODS = ("fixed", "implied")  # PIE with the fixed rule, and IMPLIED (sec. 4)


def check_learner(plugin: DomainPlugin) -> Iterator[Finding]:
    """Simulated participants (the domain's preset, else Boltzmann) and a PIE/IMPLIED replay."""
    # deferred: loads joblib, scipy
    from app.learning.replay import replay
    from app.learning.simulate import simulate_cohort

    rules = plugin.rules
    model = None if plugin.humans is not None else {"model": "boltzmann"}

    def learns() -> str | None:
        cohort = simulate_cohort(rules, 2, 1, seed=0, human_model=model, max_steps=15,
                                 condition="fixed")
        result = replay(cohort, METHODS, seed=0)
        for method in METHODS:
            l2 = result["methods"][method]["l2"]["mean"]
            if l2 is None or not math.isfinite(l2):
                return f"{method}: L2 {l2!r} after the replay"
        return None

    yield _finding("learner", f"{' and '.join(METHODS)} replay a short simulated history", learns)


def study_toml(domain: str, title: str, initial_states: list[str], *, study_id: str = "check",
               max_steps: int = 4) -> str:
    """A minimal one-task, one-condition study of `domain` (the throwaway study bots walk)."""
    states = ", ".join(f'"{s}"' for s in initial_states)
    return f'''# A minimal study of the domain {domain!r}: one task, one condition.
id = "{study_id}"
title = "{title}"
design = "between"
consent_version = "{study_id}-consent-1"
consent_text = """
You are invited to take part in a short study about how a robot learns what people prefer.
By continuing you confirm that you are 18 or older and agree to take part.
"""
instructions_title = "How the study works"
instructions_text = """
You and a robot work on a task together. Choose your own action at every step, then say whether
the robot's action was acceptable.
"""
max_steps = {max_steps}

[[demographics]]
name = "age"
label = "Age (years)"
type = "number"
min = 18
max = 100

[[conditions]]
name = "fixed"
implication = "fixed"

[[tasks]]
domain = "{domain}"
title = "{title}"
episodes = 1
initial_states = [{states}]
'''


def check_flow(plugin: DomainPlugin, bots: int) -> Iterator[Finding]:
    """A throwaway study of the domain on temporary SQLite, walked by `bots` scripted sessions."""
    g = "flow"
    if bots <= 0:
        return
    if plugin.words is None or plugin.scene is None:
        yield Finding(g, "bots walk a study", SKIP, "serving needs the words and scene layers")
        return

    def walk() -> str | None:
        return _walk(plugin, bots)

    yield _finding(g, f"{bots} bot session(s) complete a throwaway study", walk)


def _walk(plugin: DomainPlugin, bots: int) -> str | None:
    """Serve a one-task study in-process and run `implied bots` sessions through its JSON API."""
    with warnings.catch_warnings():  # Starlette 1.x deprecates the httpx-based TestClient
        warnings.simplefilter("ignore")
        # deferred: loads fastapi, httpx
        from fastapi.testclient import TestClient

    # deferred: loads fastapi, scipy, sqlalchemy
    from app.bots import run_bot
    from app.main import create_app

    with tempfile.TemporaryDirectory(prefix="check-domain-") as tmp:
        root = Path(tmp)
        study = root / "check.toml"
        ids = [str(s) for s in plugin.rules.initial_state_ids]
        study.write_text(study_toml(plugin.source if ":" in plugin.source and
                                    not plugin.distribution else plugin.id,
                                    f"Checking {plugin.id}", ids[:1]))
        url = f"sqlite:///{root / 'check.db'}"
        upgrade(url)
        settings = Settings(_env_file=None, database_url=url, studies=[study],
                            render_pool_size=0, var_dir=root / "var",
                            secret_key="check-domain", update_wait_seconds=10.0,
                            update_processes=0)
        args = argparse.Namespace(study="check", simulated=True, seed=0, max_pages=400,
                                  timeout=60.0, no_images=False, url="http://testserver")
        with TestClient(create_app(settings)) as client:
            outcomes = [run_bot(args, i, "check", client=client) for i in range(bots)]
    failed = [o for o in outcomes if not o.ok]
    if failed:
        return "; ".join(f"session {o.index + 1}: {o.error} after {o.pages} pages" for o in failed)
    return None
