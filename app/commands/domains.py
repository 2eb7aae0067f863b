"""``implied domains``: every installed domain with its version, distribution and layers."""

from __future__ import annotations

import argparse
import sys

from app.domains import DomainError, get_plugin, registry

HELP = "list the installed collaboration domains: id, version, distribution and layers"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--traceback", action="store_true",
                        help="print the full traceback of a domain that fails to load")


def run(args: argparse.Namespace) -> int:
    """One line per declared domain; 1 when some domain cannot be used (listed with why)."""
    reg = registry()
    failed = 0
    print(f"{'id':<16} {'version':<8} {'distribution':<28} layers")
    for name in reg.ids():
        try:
            plugin = get_plugin(name)
        except DomainError as error:
            failed += 1
            text = str(error) if args.traceback else str(error).splitlines()[0]
            where = ", ".join(r.where for r in reg.declared()[name])
            print(f"{name:<16} {'-':<8} {where:<28} FAILED: {text}")
            continue
        where = (f"{plugin.distribution}=={plugin.distribution_version}"
                 if plugin.distribution else "unpackaged")
        print(f"{name:<16} {plugin.version:<8} {where:<28} {', '.join(plugin.layers)}")
    if failed:
        print(f"{failed} domain(s) cannot be used (--traceback shows why)", file=sys.stderr)
    return 1 if failed else 0
