"""``implied check-domain ID [--render] [--clips] [--bots N] [--json OUT]``: the conformance kit.

Runs app.conformance on one installed domain (or a ``module:attr`` pilot): vocabulary and
dynamics along fixed seeded rollouts, participant words and the learner always; the scene with
``--render``, motion clips with ``--clips``, and N bot sessions of a throwaway study with
``--bots``. Prints PASS / WARN / FAIL / SKIP per check; exits 1 when any check FAILs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.conformance import check_domain
from app.domains import DomainError, get_plugin

HELP = "check that a domain plugin is fit for studies (rules, words, scene, clips, bots)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("domain", metavar="ID", help="an installed domain id or module:attr")
    parser.add_argument("--render", action="store_true", help="check the scene (MuJoCo)")
    parser.add_argument("--clips", action="store_true", help="check the motion clips too")
    parser.add_argument("--bots", type=int, default=0, metavar="N",
                        help="walk a throwaway study with N bot sessions (temporary SQLite)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the findings as JSON")


def run(args: argparse.Namespace) -> int:
    """Print each finding as it comes; 2 for an unknown domain, 1 when a check fails."""
    try:
        plugin = get_plugin(args.domain)
    except DomainError as error:
        print(f"implied check-domain: error: {error}", file=sys.stderr)
        return 2
    print(f"checking {plugin.id} {plugin.version} ({plugin.distribution or 'unpackaged'}"
          f"{'==' + plugin.distribution_version if plugin.distribution else ''}; layers "
          f"{', '.join(plugin.layers)})", flush=True)
    report = check_domain(plugin, render=args.render, clips=args.clips, bots=args.bots,
                          progress=lambda f: print(f.line(), flush=True))
    print(report.text().splitlines()[-1] + f" in {report.info['seconds']} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(report.to_json() + "\n")
        print(f"wrote {args.json}")
    return 0 if report.ok else 1
