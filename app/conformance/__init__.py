"""The domain conformance kit: what ``implied check-domain`` runs, importable for a lab's own CI.

    from app.conformance import check_domain, parametrize_with_checks

    @parametrize_with_checks(["my_task"])
    def test_my_task(check):
        check()

`check_domain(id, render=..., clips=..., bots=N)` returns a `Report` of PASS / WARN / FAIL /
SKIP findings, each FAIL naming the offending state and action (docs/adding-a-domain.md).
"""

from app.conformance.report import FAIL, PASS, SKIP, WARN, Finding, Report
from app.conformance.run import GROUPS, check_domain, domain_checks, parametrize_with_checks

__all__ = ["FAIL", "GROUPS", "PASS", "SKIP", "WARN", "Finding", "Report", "check_domain",
           "domain_checks", "parametrize_with_checks"]
