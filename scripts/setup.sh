#!/usr/bin/env bash
# Sets up everything facebones and its tests need, from a fresh clone: a Python venv with the
# package (editable) and its dev tools, and the npm packages in tools/ (Khronos glTF-Validator,
# three.js, playwright-core). With --tests also Blender (bpy, .venv-blender) and Debian chromium.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
need_apt=()
command -v "$PY" >/dev/null || need_apt+=(python3 python3-venv)
command -v node >/dev/null || need_apt+=(nodejs)
command -v npm >/dev/null || need_apt+=(npm)
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null
  else
    echo "setup: missing ${need_apt[*]}; install them (sudo apt-get install ${need_apt[*]}) and rerun" >&2
    exit 1
  fi
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[dev]'
(cd tools && npm ci --no-audit --no-fund --silent)
if [ "${1:-}" = "--tests" ]; then
  # what the test suite needs beyond the package: Blender as a module (own venv) and Chromium
  scripts/setup_blender.sh
  scripts/setup_browser.sh
fi
echo "setup: ready (.venv, tools/node_modules${1:+, $1})" >&2
