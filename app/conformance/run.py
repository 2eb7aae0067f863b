"""`check_domain`: every conformance check of one domain, and the same checks as pytest cases."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from functools import cache
from typing import Any

import pytest

from app.conformance.flow import check_flow, check_learner
from app.conformance.report import FAIL, Finding, Report
from app.conformance.rules import Rollout, RolloutError, check_dynamics, check_vocabulary, rollouts
from app.conformance.scene import check_motion, check_scene
from app.conformance.words import check_words
from app.domains import get_plugin
from app.domains.plugin import DomainPlugin

__all__ = ["GROUPS", "check_domain", "domain_checks", "parametrize_with_checks"]

GROUPS = ("vocabulary", "dynamics", "words", "learner", "scene", "motion", "flow")


def _plugin(domain: str | DomainPlugin) -> DomainPlugin:
    return domain if isinstance(domain, DomainPlugin) else get_plugin(domain)


@cache
def _rollouts(plugin: DomainPlugin) -> list[Rollout]:
    return rollouts(plugin.rules)


def _group(plugin: DomainPlugin, group: str, bots: int = 0) -> Iterator[Finding]:
    """The findings of one check group (rollouts played first; a crash there fails dynamics)."""
    if group == "vocabulary":
        yield from check_vocabulary(plugin.rules)
        return
    if group == "learner":
        yield from check_learner(plugin)
        return
    if group == "flow":
        yield from check_flow(plugin, bots)
        return
    try:
        runs = _rollouts(plugin)
    except RolloutError as error:
        yield Finding("dynamics", "rollouts play without raising", FAIL, str(error))
        return
    if group == "dynamics":
        yield from check_dynamics(plugin.rules, runs, rollouts(plugin.rules))
    elif group == "words":
        yield from check_words(plugin, runs)
    elif group == "scene":
        yield from check_scene(plugin, runs)
    elif group == "motion":
        yield from check_motion(plugin, runs)
    else:
        raise ValueError(f"unknown check group {group!r}; valid: {', '.join(GROUPS)}")


def selected(render: bool, clips: bool, bots: int) -> tuple[str, ...]:
    """The groups a run with these options checks (rules, words and learner always)."""
    extra = (("scene",) if render or clips else ()) + (("motion",) if clips else ()) + (
        ("flow",) if bots > 0 else ())
    return ("vocabulary", "dynamics", "words", "learner", *extra)


def check_domain(domain: str | DomainPlugin, *, render: bool = False, clips: bool = False,
                 bots: int = 0, progress: Callable[[Finding], None] | None = None) -> Report:
    """Every check of `domain` (an id, ``module:attr`` or a plugin): a Report, never raises
    for a failing check (each is a FAIL finding naming the state and action)."""
    plugin = _plugin(domain)
    report = Report(plugin.id, info={
        "version": plugin.version, "layers": list(plugin.layers), "source": plugin.source,
        "distribution": f"{plugin.distribution}=={plugin.distribution_version}"
        if plugin.distribution else "unpackaged"})
    started = time.perf_counter()
    for group in selected(render, clips, bots):
        for finding in _group(plugin, group, bots):
            report.findings.append(finding)
            if progress is not None:
                progress(finding)
    report.info["seconds"] = round(time.perf_counter() - started, 1)
    return report


def domain_checks(domain: str | DomainPlugin, groups: Iterable[str] = ("vocabulary", "dynamics",
                                                                        "words"),
                  bots: int = 0) -> list[tuple[str, Callable[[], None]]]:
    """(test id, check) pairs: each check runs one group and raises AssertionError on a FAIL."""
    plugin = _plugin(domain)

    def make(group: str) -> Callable[[], None]:
        def check() -> None:
            failed = [f for f in _group(plugin, group, bots) if f.status == FAIL]
            assert not failed, "\n".join(f.line() for f in failed)
        return check

    return [(f"{plugin.id}-{g}", make(g)) for g in groups]


def parametrize_with_checks(domains: Iterable[str | DomainPlugin], **options: Any):
    """``@parametrize_with_checks(["my_task"])`` on ``def test_domain(check): check()``: one test
    per domain and check group (scikit-learn's pattern); `options` go to `domain_checks`."""
    pairs = [p for d in domains for p in domain_checks(d, **options)]
    return pytest.mark.parametrize("check", [c for _, c in pairs], ids=[i for i, _ in pairs])
