#!/usr/bin/env bash
# Builds the Blender add-on zip: dist/facebones_blender_addon.zip, with one folder facebones_rig/
# (facebones/blender/addon/: __init__.py with bl_info, core.py, blender_manifest.toml). Installs as
# an extension (Blender 4.2+: Preferences > Get Extensions > Install from Disk, or
# bpy.ops.extensions.package_install_files) or as a legacy add-on (bpy.ops.preferences.addon_install).
# Usage: scripts/build_addon.sh [OUT.zip]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-dist/facebones_blender_addon.zip}
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] && PY=.venv/bin/python
"$PY" - "$OUT" <<'PY'
import os
import sys
import zipfile

src = "facebones/blender/addon"
out = sys.argv[1]
os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
tmp = out + ".tmp"
files = sorted(
    f for f in os.listdir(src) if f.endswith((".py", ".toml")) and os.path.isfile(os.path.join(src, f))
)
with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
    for f in files:
        info = zipfile.ZipInfo(f"facebones_rig/{f}", date_time=(2024, 1, 1, 0, 0, 0))
        info.external_attr = 0o644 << 16
        info.compress_type = zipfile.ZIP_DEFLATED
        with open(os.path.join(src, f), "rb") as fh:
            z.writestr(info, fh.read())
os.replace(tmp, out)
print(f"build_addon: wrote {out} ({', '.join(files)})", file=sys.stderr)
PY
