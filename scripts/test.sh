#!/usr/bin/env bash
# Set up (scripts/setup.sh --test), then run the linter and the whole test suite, SQLite and PostgreSQL.
# `scripts/test.sh --fast [pytest args]`: the inner loop, SQLite only, without the browser, the
# rendering (pictures and clips) and the slow system tests; CI runs the command without --fast.
set -euo pipefail
cd "$(dirname "$0")/.."
FAST=0
if [[ "${1:-}" == "--fast" ]]; then FAST=1; shift; fi
scripts/setup.sh --test

if [[ $FAST == 1 ]]; then
  unset IMPLIED_TEST_POSTGRES_URL  # the PostgreSQL variants skip
  .venv/bin/ruff check app tests bench migrations
  exec .venv/bin/python -m pytest -n 2 -m "not browser and not postgres and not render and not slow" "$@"
fi

# PostgreSQL at 127.0.0.1:5432 (trust auth, database "test"): start the local cluster if it is down.
if command -v pg_isready >/dev/null && ! pg_isready -q -h 127.0.0.1 -p 5432; then
  if command -v pg_ctlcluster >/dev/null; then
    pg_ctlcluster --skip-systemctl-redirect "$(ls /etc/postgresql | head -n1)" main start || true
  fi
fi
export IMPLIED_TEST_POSTGRES_URL=${IMPLIED_TEST_POSTGRES_URL:-postgresql+psycopg://postgres@127.0.0.1:5432/test}
export MUJOCO_GL=${MUJOCO_GL:-egl}
export IMPLIED_REQUIRE_GL=1  # render tests fail, not skip, when no GL backend can be created

.venv/bin/ruff check app tests bench migrations
.venv/bin/python -m pytest -n 2 "$@"
