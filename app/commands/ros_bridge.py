"""``implied ros-bridge --url URL --token T --ros HOST:PORT``: the lab executor through ROS."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
from pathlib import Path

HELP = "lab executor through ROS's rosbridge (extra [ros]: roslibpy); topics in docs/lab.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Server, token, rosbridge address."""
    parser.add_argument("--url", required=True, help="ws://HOST:PORT/lab/ws")
    parser.add_argument("--token", required=True, help="the study's device token")
    parser.add_argument("--ros", default="127.0.0.1:9090", help="rosbridge HOST:PORT")
    parser.add_argument("--journal", help="JSON file of the command ids handed to ROS")


def run(args: argparse.Namespace) -> int:
    """Connect to both sides and relay until interrupted."""
    try:
        # optional dependency
        import roslibpy  # noqa: F401

        # optional dependency
        from app.lab.rosbridge import RosExecutor, serve
    except ImportError:
        raise SystemExit("ros-bridge needs roslibpy: pip install 'implied-study[ros]'") from None
    host, _, port = args.ros.rpartition(":")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    executor = RosExecutor(args.url, args.token, journal_path=Path(args.journal)
                           if args.journal else None, ros_host=host or "127.0.0.1",
                           ros_port=int(port))
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(serve(executor))
    return 0
