"""``implied serve [--host H] [--port P] [--study FILE ...]``: run the study server (uvicorn)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.config import Settings
from app.db.schema import upgrade

HELP = "serve the study (migrates the embedded SQLite database to head first)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Host, port, study files, workers."""
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--study", action="append", type=Path, metavar="FILE",
                        help="study config (TOML); repeat for several (default: IMPLIED_STUDIES)")
    parser.add_argument("--log-level", default="info")


def run(args: argparse.Namespace) -> int:
    """Migrate SQLite if it is the embedded store, print the participant URL, serve."""
    # deferred: loads uvicorn
    import uvicorn

    # deferred: loads fastapi, scipy, sqlalchemy
    from app.db.engine import is_sqlite
    from app.main import create_app
    from app.study.config import load_study_file

    overrides = {"studies": [p.resolve() for p in args.study]} if args.study else {}
    settings = Settings(**overrides)
    if is_sqlite(settings.database_url):
        upgrade(settings.database_url)
    base = f"http://{args.host}:{args.port}"
    for path in settings.studies:
        try:
            config = load_study_file(path)[0]
        except (ValueError, OSError) as error:  # StudyFileError: file, line, key, did you mean
            print(f"implied serve: {error}", file=sys.stderr)
            return 2
        print(f"participant URL for {config.id}: {base}/start/{config.id}", flush=True)
    uvicorn.run(create_app(settings), host=args.host, port=args.port, log_level=args.log_level,
                proxy_headers=False)
    return 0
