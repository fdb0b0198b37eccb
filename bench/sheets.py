"""Contact sheets of every public head and character, as a newcomer makes them with the CLI.

Run: .venv/bin/python bench/sheets.py   (writes bench/sheets/<name>.png; about 3 minutes)

For each file: ``facebones rig FILE -o RIG.glb`` with the CLI's defaults (``--up y`` where the input
has no face the detector sees and the issue of a static figure applies: none here), then
``facebones render RIG.glb --sheet bench/sheets/<name>.png --size 200``: neutral and the six
emotions, front and three-quarter, framed on the face. The sheets are looked at by a person and the
verdicts (which emotions a newcomer would name) are written by hand in bench/RESULTS_sheets.md; this
script only makes the pictures and prints the commands and the rig's own ``expressions.read`` line
(the face tracker's reading) for each, so the two can be set side by side.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
OUT = HERE / "sheets"
FILES = {
    "ict": "ict-facekit/generic_neutral_mesh.obj",
    "lee-perry-smith": "lee-perry-smith/LeePerrySmith.glb",
    "mediapipe-mask": "mediapipe-canonical/canonical_face_model.obj",
    "rocketbox-head": "rocketbox-female-adult-01/head.obj",
    "rpm-head": "rpm-template-xr/head.obj",
    "robot-head": "robot-expressive-head/robot_head_neutral.obj",
    "suzanne": "suzanne/suzanneHi.obj",
    "rpm-character": "rpm-template-xr/rpm_core_Template_Mesh_XR.glb",
    "rocketbox-character": "rocketbox-female-adult-01/rocketbox-female-adult-01.glb",
    "robot-character": "robot-expressive/RobotExpressive.glb",
    "fox-character": "quaternius-fox/Fox.glb",
}
#: Pixels per sheet cell: large enough to read a mouth corner, small enough to keep the PNGs light.
CELL = 200


def _lighten(png: Path) -> None:
    """Re-save the sheet with a 128-colour palette (a third of the bytes; the flat-shaded cells lose
    nothing visible) so the committed sheets stay small."""
    from PIL import Image

    im = Image.open(png).convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    im.save(png, optimize=True)


def run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "facebones.cli", *args], capture_output=True, text=True)


def main(names: list[str]) -> None:
    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, rel in FILES.items():
            if names and name not in names:
                continue
            rig = Path(tmp) / f"{name}.glb"
            report = Path(tmp) / f"{name}.json"
            png = OUT / f"{name}.png"
            p = run(["rig", str(CORPUS / rel), "-o", str(rig), "--report", str(report)])
            if p.returncode:
                print(f"{name}: rig failed: {p.stderr.strip()}")
                continue
            q = run(["render", str(rig), "--sheet", str(png), "--size", str(CELL)])
            if q.returncode:
                print(f"{name}: render failed: {q.stderr.strip()}")
                continue
            _lighten(png)
            rep = json.loads(report.read_text())
            read = (rep.get("expressions") or {}).get("read") or {}
            print(
                f"{name}: facebones rig <corpus>/{rel} -o {name}.glb && "
                f"facebones render {name}.glb --sheet {png.name} --size {CELL}"
            )
            print(f"  tracker reads {read.get('reads')} of {read.get('of')}")
            for w in read.get("warnings", []):
                print(f"    {w}")


if __name__ == "__main__":
    main(sys.argv[1:])
