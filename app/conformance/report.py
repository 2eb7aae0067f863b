"""One result per check: PASS, WARN or FAIL with the offending state and action."""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["FAIL", "PASS", "SKIP", "WARN", "Finding", "Report"]

PASS, WARN, FAIL, SKIP = "PASS", "WARN", "FAIL", "SKIP"


@dataclass(frozen=True)
class Finding:
    """One check's outcome; `detail` names the offending state and action when it is not PASS."""

    group: str  # vocabulary, dynamics, words, scene, motion, learner, flow
    check: str  # what was checked, in words
    status: str
    detail: str = ""

    def line(self) -> str:
        """``PASS dynamics: items conserved`` (+ the detail on the next lines)."""
        head = f"{self.status:4s} {self.group}: {self.check}"
        return f"{head}\n       {self.detail.replace(chr(10), chr(10) + '       ')}" \
            if self.detail else head


@dataclass
class Report:
    """Every finding of one `check_domain` run."""

    domain: str
    findings: list[Finding] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)  # distribution, version, seconds

    def extend(self, findings: Iterable[Finding]) -> None:
        self.findings.extend(findings)

    @property
    def ok(self) -> bool:
        """True when no check FAILed (WARN and SKIP do not fail a domain)."""
        return all(f.status != FAIL for f in self.findings)

    def failures(self) -> list[Finding]:
        return [f for f in self.findings if f.status == FAIL]

    def text(self) -> str:
        """The findings one per line and a closing count per status."""
        counts = {s: sum(f.status == s for f in self.findings) for s in (PASS, WARN, FAIL, SKIP)}
        tail = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
        return "\n".join([*(f.line() for f in self.findings), f"{self.domain}: {tail}"])

    def to_json(self) -> str:
        return json.dumps({"domain": self.domain, "ok": self.ok, "info": self.info,
                           "findings": [asdict(f) for f in self.findings]}, indent=2)
