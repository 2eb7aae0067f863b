#!/usr/bin/env bash
# Set up, then serve the Study A demo on the embedded SQLite database (migrated on start).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
exec .venv/bin/implied serve --study studies/study_a.toml "$@"
