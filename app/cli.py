"""The ``implied`` command: each subcommand lives in ``app/commands/<name>.py``.

A command module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Modules are imported only when their command runs, so ``implied --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

COMMANDS = {
    "serve": "app.commands.serve",
    "migrate": "app.commands.migrate",
    "simulate": "app.commands.simulate",
    "create-admin": "app.commands.create_admin",
    "users": "app.commands.users",
    "bots": "app.commands.bots",
    "export": "app.commands.export",
    "evaluate": "app.commands.evaluate",
    "render-clip": "app.commands.render_clip",
    "power": "app.commands.power",
    "domains": "app.commands.domains",
    "robot-sim": "app.commands.robot_sim",
    "lab-token": "app.commands.lab_token",
    "ros-bridge": "app.commands.ros_bridge",
    "check-study": "app.commands.check_study",
    "check-domain": "app.commands.check_domain",
    "new-domain": "app.commands.new_domain",
}


def build_parser() -> argparse.ArgumentParser:
    """One parser with a subparser per available command."""
    parser = argparse.ArgumentParser(prog="implied", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = import_module(module_name)
        command = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse `argv` and run the chosen command; argparse exits with code 2 on bad arguments."""
    args = build_parser().parse_args(argv)
    args._argv = list(sys.argv[1:] if argv is None else argv)  # e.g. a report's provenance
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
