#!/usr/bin/env bash
# Set up (scripts/setup.sh --test), then run the linter and the whole test suite, SQLite and PostgreSQL.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test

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
