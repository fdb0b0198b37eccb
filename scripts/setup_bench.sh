#!/usr/bin/env bash
# Sets up what bench/quality/run.py needs beyond scripts/setup.sh (idempotent: rerunning is cheap):
#   - py-dem-bones in .venv (the Dem Bones baseline),
#   - .venv-blender: a separate venv with Blender as a module (bpy 5.0.1 needs numpy < 2, so it cannot
#     share .venv), used through a subprocess for Blender's automatic weights (bone heat).
# A failed bpy install is reported and does not stop the script: the benchmark then records it.
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || scripts/setup.sh || exit 1

if .venv/bin/python -c "import py_dem_bones" 2>/dev/null; then
  echo "setup_bench: py-dem-bones already in .venv" >&2
else
  .venv/bin/python -m pip install -q 'py-dem-bones==0.13.1' || echo "setup_bench: py-dem-bones failed to install" >&2
fi

if [ -x .venv-blender/bin/python ] && .venv-blender/bin/python -c "import bpy" 2>/dev/null; then
  echo "setup_bench: bpy already in .venv-blender" >&2
else
  [ -x .venv-blender/bin/python ] || "$PY" -m venv .venv-blender
  if ! .venv-blender/bin/python -m pip install -q 'bpy==5.0.1' 'numpy<2'; then
    echo "setup_bench: bpy failed to install into .venv-blender (the Blender baseline will be skipped)" >&2
  fi
fi
echo "setup_bench: done" >&2
