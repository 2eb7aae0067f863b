"""``implied new-domain NAME --out DIR``: write an installable domain package to start from."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.scaffold import new_domain

HELP = "write a new domain package (entry point, rules, words, scene, study, test) to edit"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help="the domain id, e.g. pantry (lower case, digits, _)")
    parser.add_argument("--out", type=Path, required=True, help="directory to create")


def run(args: argparse.Namespace) -> int:
    """Write the files and say what to run next; 2 on a bad name or a non-empty directory."""
    try:
        written = new_domain(args.name, args.out)
    except ValueError as error:
        print(f"implied new-domain: error: {error}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {path}")
    print(f"\nnext:\n  .venv/bin/pip install -e {args.out}\n  .venv/bin/implied domains\n"
          f"  .venv/bin/implied check-domain {args.name} --render --clips --bots 2\n"
          "(docs/adding-a-domain.md walks through the rest)")
    return 0
