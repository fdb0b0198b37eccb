#!/usr/bin/env bash
# Sets up Blender as a Python module for the FBX export and the Blender tests: a separate venv
# .venv-blender (Python 3.11, which bpy 5.0.1 needs) with bpy and numpy < 2 (bpy's numpy). It is kept
# apart from .venv (numpy 2) and used only through subprocesses (facebones/blender/fbx.py, the tests).
# Idempotent: a second run only checks the versions. Override the interpreter with PYTHON311=...
set -euo pipefail
cd "$(dirname "$0")/.."
BPY_VERSION=5.0.1
VENV=.venv-blender
PY=${PYTHON311:-python3.11}
if ! command -v "$PY" >/dev/null; then
  echo "setup_blender: $PY not found; bpy $BPY_VERSION needs Python 3.11 (set PYTHON311=/path/to/python3.11)" >&2
  exit 1
fi
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c "import sys; assert sys.version_info[:2] == (3, 11)" 2>/dev/null; then
  echo "setup_blender: $VENV is not a Python 3.11 venv; remove it and rerun" >&2
  exit 1
fi
have=$("$VENV/bin/python" - <<'PY' 2>/dev/null || true
from importlib.metadata import version
try:
    print(version("bpy"), version("numpy"))
except Exception:
    pass
PY
)
bpy_have=${have%% *}
np_have=${have##* }
if [ "$bpy_have" != "$BPY_VERSION" ] || [ "${np_have%%.*}" != "1" ]; then
  "$VENV/bin/python" -m pip install -q --upgrade pip
  # bpy's wheel is ~360 MB; numpy 1.26 is the one its Python modules are built against.
  "$VENV/bin/python" -m pip install -q "bpy==$BPY_VERSION" "numpy<2"
fi
# Smoke test: bpy imports headless and has the glTF importer and FBX exporter.
"$VENV/bin/python" - <<'PY'
import bpy

assert hasattr(bpy.ops.import_scene, "gltf") and hasattr(bpy.ops.export_scene, "fbx")
PY
echo "setup_blender: ready ($VENV: bpy $BPY_VERSION, numpy $("$VENV/bin/python" -c 'import numpy; print(numpy.__version__)'))" >&2
