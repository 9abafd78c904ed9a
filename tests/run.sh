#!/usr/bin/env bash
# The whole test suite, from a fresh clone: venv + packages, lint, format, types, pytest.
# Usage: bash tests/run.sh [extra pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e '.[test]'

# Browser tests drive a system Chromium (Playwright cannot download its own browser here):
# $PUSHLAB_CHROMIUM, else chromium / chromium-browser on PATH, else /usr/bin/chromium
# (app/bench/browser.py). Without one they fail, never skip; so find it or install it up front.
have_chromium() {
  if [ -n "${PUSHLAB_CHROMIUM:-}" ]; then [ -x "$PUSHLAB_CHROMIUM" ]; return; fi
  command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 \
    || [ -x /usr/bin/chromium ]
}
if ! have_chromium; then
  if [ -z "${PUSHLAB_CHROMIUM:-}" ] && [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  fi
  if ! have_chromium; then
    echo "tests/run.sh: no Chromium for the browser tests (${PUSHLAB_CHROMIUM:+PUSHLAB_CHROMIUM=$PUSHLAB_CHROMIUM is not executable; }looked for chromium, chromium-browser, /usr/bin/chromium)." >&2
    echo "  Install it as root: apt-get install -y chromium   (or: sudo apt-get install -y chromium)" >&2
    echo "  or point PUSHLAB_CHROMIUM at a Chromium executable, then run tests/run.sh again." >&2
    exit 1
  fi
fi

.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
.venv/bin/pytest "$@"
