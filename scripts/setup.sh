#!/usr/bin/env bash
# Set up everything the project needs on a fresh Debian machine: system libraries, .venv, the package.
# Idempotent: a second run only checks. Usage: scripts/setup.sh [--test]
set -euo pipefail
cd "$(dirname "$0")/.."

want_test=0
[ "${1:-}" = "--test" ] && want_test=1

# System packages: GL for headless MuJoCo (EGL, OSMesa fallback), fonts for labels, Chromium for
# browser tests. Installed only when missing; apt-get needs root (CI and dev machines run as root).
need=()
for pkg in libegl1 libgl1-mesa-dri libosmesa6 fonts-dejavu-core; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ "$want_test" = 1 ]; then
  dpkg -s chromium >/dev/null 2>&1 || need+=(chromium)
fi
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  else
    echo "setup: missing system packages ${need[*]} (run as root or install them)" >&2
  fi
fi

# Python environment.
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
EXAMPLE=examples/toolbox_domain  # the example domain package (issue 22): installed for the tests
stamp_for() { echo ".venv/.installed-$( (cat pyproject.toml "$EXAMPLE/pyproject.toml"; echo "$1") | sha256sum | cut -c1-16)"; }
stamp=$(stamp_for "$want_test")
# An install with the test extras also serves: the plain set-up then has nothing to do.
if [ ! -f "$stamp" ] && ! { [ "$want_test" = 0 ] && [ -f "$(stamp_for 1)" ]; }; then
  .venv/bin/python -m pip install -q --upgrade pip
  if [ "$want_test" = 1 ]; then
    .venv/bin/python -m pip install -q -e ".[test]" -e "$EXAMPLE"
  else
    .venv/bin/python -m pip install -q -e .
  fi
  rm -f .venv/.installed-*
  touch "$stamp"
fi
