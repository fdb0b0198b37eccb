"""Rig a library of heads: :func:`batch` (what ``facebones batch`` runs).

Inputs are mesh files, folders (searched recursively for the loader's extensions) and manifests
(CSV or JSON lines with a ``path`` column / key and optional per-asset rig options, and ``audio`` /
``text`` to lip-sync that head's rig to a recording, :func:`facebones.lipsync.speak`). Each head is
rigged by :func:`facebones.engines.task.run_asset` on an engine (a local process pool or Ray tasks,
:mod:`facebones.engines`) and saved as ``OUT_DIR/<stem>.<format>``; ``OUT_DIR/manifest.jsonl`` gets
one JSON row per asset. A bad asset is a ``failed`` row, never the end of the batch. A rerun skips
(``skipped``) every asset whose input path, input bytes (SHA-256) and options are unchanged and
whose output exists, or whose earlier run failed on its input (the same bytes fail the same way:
``retry_failed`` runs them again; workers that died, write errors and internal errors are always
retried); so a batch killed half way resumes where it stopped.

Every rig written is recorded. The order, for each asset that finishes:

1. the worker writes the rig atomically under a temporary name, ``OUT_DIR/.facebones-partial/<name>``
   (:data:`PARTIAL_DIR`), never under its final name;
2. the batch removes an earlier rig at the final name (a row of another run never stands for a new
   file), then appends the asset's row to ``manifest.jsonl`` (one ``write`` of one line);
3. then renames the rig to its final name.

So a rig is in the manifest before it is visible under its final name: a batch killed at any point
(SIGKILL, out of memory) leaves no unrecorded rig in ``OUT_DIR``; a row whose rig never got its name
is rerun (a ``done`` row stands only with its file). While a batch runs, and after it is killed, the
manifest may hold several rows for one output: the last one stands. At the end the manifest is
rewritten whole, atomically (:func:`facebones.io.write_text`): this run's rows in input order, then
the earlier rows of assets not in this run. Temporary rigs of a killed batch are removed by the next
run.

SIGINT and SIGTERM (to the batch or its process group) stop it cleanly: no more assets are handed out,
the running ones finish and are recorded, the manifest is rewritten, and :class:`Interrupted` (a
:class:`KeyboardInterrupt`: ``facebones batch`` exits 130) is raised; a second signal stops the
running assets too. A rerun resumes. The workers die with the batch however it dies
(:mod:`facebones.engines`).

Input is sacred: a batch whose rig or manifest would be written onto one of its inputs (a head, a
landmarks, expressions or audio file, an input manifest: same file by device and inode, as
:func:`os.path.samefile`) is refused before any work.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import __version__
from .engines.task import RIG_OPTIONS, SPEECH_OPTIONS, sha256_file, speech_options
from .errors import FacebonesError

__all__ = ["batch", "discover", "read_manifest", "Interrupted", "MANIFEST_NAME", "FORMATS"]

log = logging.getLogger("facebones.batch")

#: The manifest a batch writes in its output folder.
MANIFEST_NAME = "manifest.jsonl"
#: ``format`` → output extension.
FORMATS = {"glb": ".glb", "usda": ".usda", "usdc": ".usdc", "fbx": ".fbx"}
#: Input files read as manifests (lists of assets), not meshes.
MANIFEST_SUFFIXES = (".csv", ".jsonl", ".ndjson", ".json")
#: The folder of ``OUT_DIR`` where workers write rigs before the batch records and renames them.
PARTIAL_DIR = ".facebones-partial"
#: The signals that stop a batch cleanly (where the platform has them).
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM") if hasattr(signal, n))
_INT_OPTIONS = ("bones", "seed", "runs")
_BOOL_OPTIONS = ("clips", "arkit", "visemes")
_FILE_OPTIONS = ("landmarks", "expressions")
#: Per-asset files named by a manifest (relative to it), hashed into ``option_files`` (a changed
#: file reruns its asset) and never written onto: the JSON option files and the ``audio`` recording.
_PATH_OPTIONS = (*_FILE_OPTIONS, "audio")
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")
#: Fields of a manifest row, in order (``traceback`` is added for internal errors).
ROW_FIELDS = (
    "input",
    "sha256",
    "options",
    "option_files",
    "output",
    "status",
    "error",
    "error_kind",
    "wall_s",
    "vertices",
    "bones",
    "face_found",
    "face_confidence",
    "warnings",
    "speech",
    "facebones",
)


@dataclass
class Asset:
    """One head of a batch: its input path (absolute), its own options, where it was listed."""

    input: Path
    options: dict = field(default_factory=dict)
    origin: str = ""


# ----------------------------------------------------------------------------- inputs


def _mesh_suffix(p: Path) -> str:
    return ".obj.gz" if p.name.lower().endswith(".obj.gz") else p.suffix.lower()


def _stem(p: Path) -> str:
    return p.name[: -len(".obj.gz")] if _mesh_suffix(p) == ".obj.gz" else p.stem


def _is_within(p: Path, folder: Path) -> bool:
    try:
        p.relative_to(folder)
        return True
    except ValueError:
        return False


def _folder_meshes(folder: Path, exclude: Path | None) -> list[Path]:
    """Mesh files under ``folder`` (recursive), by the loader's extensions; hidden files and folders,
    the batch's own output folder and the rigs its manifest records (an output folder that is the
    input folder) left out; sorted by relative path."""
    from .io import SUPPORTED

    rigs = set()
    if exclude is not None:
        rigs = {(exclude / Path(r["output"]).name) for r in _read_previous(exclude / MANIFEST_NAME)}

    exts = set(SUPPORTED) | {".obj.gz"}
    found = []
    for dirpath, dirnames, filenames in os.walk(folder):
        d = Path(dirpath)
        dirnames[:] = sorted(
            n for n in dirnames if not n.startswith(".") and not (exclude and (d / n).resolve() == exclude)
        )
        for n in filenames:
            p = d / n
            if not n.startswith(".") and _mesh_suffix(p) in exts and p.resolve() not in rigs:
                found.append(p.resolve())
    return sorted(found, key=lambda p: p.relative_to(folder.resolve()).as_posix())


def _csv_value(key: str, raw: str, base: Path) -> Any:
    """A CSV cell as the rig option it sets (a value the rig rejects is left for its message)."""
    s = raw.strip()
    if key in _INT_OPTIONS:
        try:
            return int(s)
        except ValueError:
            return s
    if key in _BOOL_OPTIONS:
        return True if s.lower() in _TRUE else False if s.lower() in _FALSE else s
    if key in _PATH_OPTIONS:
        return str((base / s).resolve())
    return s


def _check_columns(keys: Iterable[str], where: str) -> None:
    unknown = [k for k in keys if k != "path" and k not in RIG_OPTIONS and k not in SPEECH_OPTIONS]
    if unknown:
        raise FacebonesError(
            f"{where}: unknown column {unknown[0]!r}; a manifest has path and optional "
            f"{', '.join(RIG_OPTIONS + SPEECH_OPTIONS)}"
        )


def read_manifest(path: str | os.PathLike) -> list[Asset]:
    """The assets of a manifest file: CSV with a header, JSON lines, or a JSON array of objects.

    Parameters
    ----------
    path : path-like
        ``.csv`` (a ``path`` column and optional columns named after :func:`facebones.rig`'s
        options, empty cells meaning the batch's value) or ``.jsonl`` / ``.ndjson`` / ``.json`` (one
        object per line, or one array, with a ``path`` key and optional option keys). Besides the rig
        options, ``audio`` (a recording) and ``text`` (its transcript) lip-sync that asset's rig
        (made with visemes) with :func:`facebones.lipsync.speak`. Relative paths (the heads,
        ``landmarks``, ``expressions`` and ``audio`` files) are relative to the manifest's folder.

    Returns
    -------
    list of Asset

    Raises
    ------
    FacebonesError
        Unreadable file, bad JSON, no ``path``, an unknown column (one line, with the line number).
        Per-asset option values are not checked here: a bad one fails that asset only.
    """
    src = Path(path)
    base = src.resolve().parent
    try:
        text = src.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FacebonesError(f"{src}: cannot read the manifest ({exc})") from None
    items: list[tuple[int, dict]] = []
    if src.suffix.lower() == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        if not reader.fieldnames or "path" not in [f.strip() for f in reader.fieldnames]:
            raise FacebonesError(f"{src}: a CSV manifest needs a header with a path column")
        _check_columns([f.strip() for f in reader.fieldnames], str(src))
        for row in reader:
            row = {(k or "").strip(): v for k, v in row.items()}
            if not (row.get("path") or "").strip():
                continue
            opts = {k: _csv_value(k, v, base) for k, v in row.items() if k != "path" and v and v.strip()}
            items.append((reader.line_num, {"path": row["path"].strip(), **opts}))
    else:
        stripped = text.strip()
        objs: list[tuple[int, Any]] = []
        if stripped.startswith("["):
            try:
                objs = list(enumerate(json.loads(stripped), 1))
            except json.JSONDecodeError as exc:
                raise FacebonesError(f"{src}: not valid JSON ({exc})") from None
        else:
            for n, line in enumerate(text.splitlines(), 1):
                if line.strip():
                    try:
                        objs.append((n, json.loads(line)))
                    except json.JSONDecodeError as exc:
                        raise FacebonesError(f"{src}:{n}: not valid JSON ({exc})") from None
        for n, obj in objs:
            if not isinstance(obj, Mapping) or not isinstance(obj.get("path"), str) or not obj["path"]:
                raise FacebonesError(f"{src}:{n}: each entry must be an object with a path")
            _check_columns(obj, f"{src}:{n}")
            row = {k: v for k, v in obj.items() if v is not None}
            for k in _PATH_OPTIONS:
                if isinstance(row.get(k), str):
                    row[k] = str((base / row[k]).resolve())
            items.append((n, row))
    return [
        Asset(
            input=(base / row["path"]).resolve(),
            options={k: v for k, v in row.items() if k != "path"},
            origin=f"{src}:{n}",
        )
        for n, row in items
    ]


def discover(inputs: Sequence[str | os.PathLike] | str | os.PathLike, out_dir=None) -> list[Asset]:
    """The assets of a batch's inputs, in order, duplicates dropped.

    Parameters
    ----------
    inputs : path-like or sequence of them
        Mesh files, folders (recursive; by the loader's extensions; hidden entries and ``out_dir``
        skipped) and manifests (:data:`MANIFEST_SUFFIXES`, :func:`read_manifest`).
    out_dir : path-like, optional
        The batch's output folder, never searched for inputs.

    Raises
    ------
    FacebonesError
        An input that does not exist, a bad manifest.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    exclude = Path(out_dir).resolve() if out_dir is not None else None
    assets: list[Asset] = []
    for item in inputs:
        p = Path(item)
        if not p.exists():
            raise FacebonesError(f"{p}: no such file or folder; give mesh files, folders or a manifest")
        if p.is_dir():
            assets += [Asset(m, {}, str(p)) for m in _folder_meshes(p, exclude)]
        elif p.suffix.lower() in MANIFEST_SUFFIXES:
            assets += read_manifest(p)
        else:
            assets.append(Asset(p.resolve(), {}, str(p)))
    seen, unique = set(), []
    for a in assets:
        key = (str(a.input), json.dumps(a.options, sort_keys=True, default=str))
        if key not in seen:
            seen.add(key)
            unique.append(a)
    return unique


def _output_names(assets: list[Asset], options: list[dict], ext: str) -> list[str]:
    """``<stem><ext>`` per asset; stems shared by several assets (any case) all get ``-<8 hex>`` of the
    input path (and of the options, for one path listed with several), so names never depend on order."""
    by_stem: dict[str, list[int]] = {}
    for i, a in enumerate(assets):
        by_stem.setdefault(_stem(a.input).casefold(), []).append(i)
    paths = [str(a.input) for a in assets]
    names = []
    for i, a in enumerate(assets):
        stem = _stem(a.input)
        if len(by_stem[stem.casefold()]) > 1:
            key = paths[i]
            if paths.count(key) > 1:
                key += "\0" + json.dumps(options[i], sort_keys=True)
            stem = f"{stem}-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
        names.append(stem + ext)
    return names


# ----------------------------------------------------------------------------- options


def _rig_defaults() -> dict[str, Any]:
    import inspect

    from .api import rig

    sig = inspect.signature(rig)
    return {k: sig.parameters[k].default for k in RIG_OPTIONS}


def _json(obj: Any) -> Any:
    from .api import strict_json

    return json.loads(json.dumps(strict_json(obj), default=str))


def _effective(defaults: dict, common: dict, own: dict) -> dict:
    """The options one asset is rigged with: defaults < the batch's < its own (its ``bones`` or
    ``density`` replaces both of the batch's); with ``audio`` or ``text``, visemes on."""
    opts = {**defaults, **common}
    if "bones" in own or "density" in own:
        opts["bones"], opts["density"] = defaults["bones"], defaults["density"]
    opts.update(own)
    return _json(speech_options(opts))


def _option_files(opts: dict) -> dict[str, str | None]:
    """The SHA-256 of the files (landmarks, expressions, audio) an asset names: a changed file reruns it."""
    out = {}
    for k in _PATH_OPTIONS:
        v = opts.get(k)
        if isinstance(v, str):
            try:
                out[k] = sha256_file(v)
            except OSError:
                out[k] = None
    return out


def _check_common(common: dict) -> None:
    """The batch-wide rig options, checked before any work (a bad one would fail every asset)."""
    from .api import ParameterError, _check_params, read_json

    unknown = [k for k in common if k not in RIG_OPTIONS]
    if unknown:
        raise ParameterError(unknown[0], f"is not an option of facebones.rig ({', '.join(RIG_OPTIONS)})")
    d = _rig_defaults() | common
    _check_params(
        d["bones"], d["density"], d["seed"], d["runs"], d["up"], d["forward"], None, d["clips"], d["arkit"]
    )
    for k in _FILE_OPTIONS:
        if isinstance(d[k], (str, os.PathLike)):
            read_json(d[k], k)


def _check_format(fmt: str, out_dir: Path) -> str:
    from .api import ParameterError, check_output

    if fmt not in FORMATS:
        raise ParameterError("format", f"must be one of {', '.join(FORMATS)}, got {fmt!r}")
    ext = FORMATS[fmt]
    check_output(out_dir / f"check{ext}")  # FBX: Blender installed
    if fmt.startswith("usd"):
        try:
            import pxr  # noqa: F401
        except ImportError:
            from .usd import MISSING_USD

            raise FacebonesError(MISSING_USD) from None
    return ext


# ----------------------------------------------------------------------------- manifest


def _read_previous(path: Path) -> list[dict]:
    """The rows of an earlier run's manifest (lines that are not rows are ignored)."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return []
    rows = []
    for line in lines:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and isinstance(row.get("output"), str):
            rows.append(row)
    return rows


def _row(asset_input: str, options: dict, files: dict, output: str, res: dict) -> dict:
    row = {
        "input": asset_input,
        "sha256": res.get("sha256"),
        "options": options,
        "option_files": files,
        "output": output,
        "status": res.get("status"),
        "error": res.get("error"),
        "error_kind": res.get("error_kind"),
        "wall_s": res.get("wall_s"),
        "vertices": res.get("vertices"),
        "bones": res.get("bones"),
        "face_found": res.get("face_found"),
        "face_confidence": res.get("face_confidence"),
        "warnings": list(res.get("warnings") or []),
        "speech": res.get("speech"),
        "facebones": res.get("facebones", __version__),
    }
    if res.get("traceback"):
        row["traceback"] = res["traceback"]
    return row


def _can_skip(prev: dict | None, row: dict, retry_failed: bool) -> bool:
    """Whether an earlier row stands for this asset: same input, options and bytes, and a result that
    would not change (its output still there; or a failure on its input)."""
    if prev is None or prev.get("input") != row["input"]:
        return False
    if prev.get("options") != row["options"] or (prev.get("option_files") or {}) != row["option_files"]:
        return False
    if prev.get("status") not in ("done", "failed", "skipped") or not prev.get("sha256"):
        return False
    if prev.get("error"):
        if retry_failed or prev.get("error_kind") != "input":
            return False
    elif not Path(row["output"]).is_file():
        return False
    try:
        return sha256_file(row["input"]) == prev["sha256"]
    except OSError:
        return False


class _Manifest:
    """The manifest file: this run's rows in input order (an earlier row where this run has none yet),
    then the earlier rows of assets not in this run. A finished asset's row is appended at once
    (:meth:`record`); the file is rewritten whole, atomically, at the end (:meth:`write`)."""

    def __init__(self, path: Path, n: int, previous: list[dict], names: list[str]):
        self.path = path
        self.rows: list[dict | None] = [None] * n
        by_name = {Path(r["output"]).name: r for r in previous}  # several rows for one output: the last
        self.previous = [by_name.get(nm) for nm in names]
        mine = set(names)
        self.others = [r for r in by_name.values() if Path(r["output"]).name not in mine]
        self._fd: int | None = None

    def record(self, i: int, row: dict) -> None:
        """Row ``i`` of this run, appended to the file now (one line, one ``write``)."""
        self.rows[i] = row
        data = (json.dumps(row, allow_nan=False) + "\n").encode("utf-8")
        try:
            if self._fd is None:
                self._fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
                size = os.fstat(self._fd).st_size
                if size and os.pread(self._fd, 1, size - 1) != b"\n":  # a line cut by a killed writer
                    data = b"\n" + data
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view) :]
        except OSError as exc:
            raise FacebonesError(f"{self.path}: cannot write the manifest ({exc.strerror})") from None

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def write(self) -> None:
        """The whole file, rewritten atomically."""
        from .io import write_text

        self.close()
        rows = [r if r is not None else p for r, p in zip(self.rows, self.previous, strict=True)]
        lines = [json.dumps(r, allow_nan=False) for r in rows if r is not None]
        lines += [json.dumps(r) for r in self.others]
        write_text(self.path, "".join(line + "\n" for line in lines))


class Interrupted(KeyboardInterrupt):
    """A batch stopped by SIGINT or SIGTERM, after recording every asset that finished.

    Attributes
    ----------
    rows : list of dict
        The rows of this run written to the manifest (the assets that finished or were skipped).
    signum : int
        The signal.
    """

    def __init__(self, rows: list[dict], signum: int | None):
        name = signal.Signals(signum).name if signum else "a signal"
        super().__init__(f"batch interrupted by {name}")
        self.rows = rows
        self.signum = signum


@contextlib.contextmanager
def _stop_on_signals(stop):
    """SIGINT / SIGTERM set ``stop`` (the engine stops handing out work) while the batch runs; only in
    the main thread (where Python runs handlers), and never for a signal this process ignores."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _handler(signum, frame):
        first = not stop.requested
        stop.request(signum)
        if first:
            log.warning(
                "%s: finishing the running heads and writing the manifest; again to stop them now",
                signal.Signals(signum).name,
            )

    saved = {}
    for sig in STOP_SIGNALS:
        prev = signal.getsignal(sig)
        if prev is signal.SIG_IGN:  # nohup, a background job: keep ignoring it
            continue
        saved[sig] = prev
        signal.signal(sig, _handler)
    try:
        yield
    finally:
        for sig, prev in saved.items():
            signal.signal(sig, prev if prev is not None else signal.SIG_DFL)


def _clear_partial(folder: Path) -> None:
    """Remove the temporary rigs (of this run, or of a killed one) and their folder."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        if not e.is_dir(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(e.path)
    with contextlib.suppress(OSError):
        folder.rmdir()


def _check_sacred(
    inputs: Sequence, assets: list[Asset], options: list[dict], outputs: list[Path], out: Path
) -> None:
    """Refuse, before any work, a batch that would write onto one of its inputs (same device and inode,
    as :func:`os.path.samefile`): a rig or the manifest onto a head, a landmarks / expressions / audio
    file or an input manifest; or an input inside :data:`PARTIAL_DIR`, whose files a batch removes."""
    held: dict[tuple[int, int], tuple[str, str]] = {}

    def hold(p: str | os.PathLike, what: str) -> None:
        try:
            st = os.stat(p)
        except OSError:
            return
        held.setdefault((st.st_dev, st.st_ino), (str(p), what))

    for a, opts in zip(assets, options, strict=True):
        hold(a.input, "a head")
        for k in _PATH_OPTIONS:
            if isinstance(opts.get(k), str):
                hold(opts[k], f"the {k} file of {a.input.name}")
    for item in inputs:
        if Path(item).suffix.lower() in MANIFEST_SUFFIXES and Path(item).is_file():
            hold(Path(item).resolve(), "an input manifest")
    targets = [(p, f"the rig of {a.input}") for p, a in zip(outputs, assets, strict=True)]
    targets.append((out / MANIFEST_NAME, "the batch manifest"))
    for target, what in targets:
        try:
            st = os.stat(target)
        except OSError:
            continue
        hit = held.get((st.st_dev, st.st_ino))
        if hit is not None:
            raise FacebonesError(
                f"{target}: {what} would be written onto the input {hit[0]} ({hit[1]}); "
                "choose an output folder (-o) where no input is overwritten"
            )
    partial = os.path.realpath(out / PARTIAL_DIR)
    for p, what in held.values():
        if _is_within(Path(os.path.realpath(p)), Path(partial)):
            raise FacebonesError(f"{p}: {what} inside {partial}, the batch's temporary folder; move it")


def _commit(manifest: _Manifest, job: dict, row: dict) -> dict:
    """Record a finished asset, in the order that leaves no unrecorded rig: an earlier rig at the final
    name removed, the row appended, then the rig renamed from its temporary name. Returns the row
    standing (a rename that fails makes it a failed ``output`` row)."""
    final, part = Path(job["output"]), Path(job["partial"])
    if row["status"] != "done":
        manifest.record(job["index"], row)
        return row
    with contextlib.suppress(FileNotFoundError):
        os.unlink(final)
    manifest.record(job["index"], row)
    try:
        os.replace(part, final)
    except OSError as exc:
        row = {
            **row,
            "status": "failed",
            "error": f"facebones: error: {final}: cannot move the rig into place ({exc.strerror}); "
            "a rerun retries it",
            "error_kind": "output",
            "bones": None,
        }
        manifest.record(job["index"], row)
    return row


# ----------------------------------------------------------------------------- entry point


def _report_line(row: dict) -> None:
    for w in row["warnings"]:
        log.warning("%s", w.removeprefix("facebones: "))
    if row["status"] == "failed":
        log.error("%s", row["error"].removeprefix("facebones: "))


def batch(
    inputs: Sequence[str | os.PathLike] | str | os.PathLike,
    out_dir: str | os.PathLike,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    format: str = "glb",
    *,
    force: bool = False,
    retry_failed: bool = False,
    progress: bool | None = None,
    **rig_options: Any,
) -> list[dict]:
    """Rig many heads into ``out_dir``, on a local process pool or Ray (what ``facebones batch`` does).

    Parameters
    ----------
    inputs : path-like or sequence of them
        Mesh files, folders (searched recursively for OBJ, PLY, STL, OFF, GLB/glTF, FBX, NPZ) and
        manifests (``.csv``, ``.jsonl``: a ``path`` column / key and optional per-asset rig options,
        :func:`read_manifest`).
    out_dir : path-like
        Created if missing. Gets ``<stem>.<format>`` per head (a stem shared by several inputs gets
        ``-<8 hex of the path>``) and ``manifest.jsonl``.
    engine : {"local", "ray"}
        ``local``: a process pool on this machine. ``ray``: Ray tasks (``pip install
        'facebones[ray]'``); the files are the same bytes.
    workers : int, optional
        Worker processes (local) or CPUs of the local Ray; with ``address``, the most tasks in
        flight. Default: the CPU count (for a cluster, its CPUs).
    address : str, optional
        A running Ray cluster to join (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``); only
        with ``engine="ray"``. None: a local Ray for the batch, or the one this process already
        initialised.
    format : {"glb", "usda", "usdc", "fbx"}
        The rigs' file format (USD needs the ``usd`` extra, FBX Blender).
    force : bool
        Rig every asset again, skipping none.
    retry_failed : bool
        Also rerun the assets that failed on their input last time.
    progress : bool, optional
        A progress bar with ETA on stderr; None: only when stderr is a terminal.
    **rig_options
        :func:`facebones.rig`'s options for every asset (``bones``, ``density``, ``seed``, ``runs``,
        ``up``, ``forward``, ``landmarks``, ``expressions``, ``clips``, ``arkit``); a manifest's
        per-asset values override them.

    Returns
    -------
    list of dict
        This run's manifest rows, in input order: ``input`` (absolute path), ``sha256`` (of the
        input's bytes), ``options`` (all of the rig options used), ``option_files`` (SHA-256 of the
        landmarks / expressions / audio files named), ``output``, ``status`` (``done``, ``failed`` or
        ``skipped``: unchanged since a run whose row stands, its ``error`` kept if that run failed),
        ``error`` (the line ``facebones rig`` prints for the failure), ``error_kind`` (``input``,
        ``output``, ``internal``, ``lost``), ``wall_s``, ``vertices``, ``bones``, ``face_found``,
        ``face_confidence`` (mean landmark confidence, 0 without a face), ``warnings``, ``speech``
        (an asset with ``audio`` / ``text``: the lip-sync clip appended to its rig, ``clip``,
        ``source``, ``frames``, ``duration_s``, ``fps``, ``words``, ``warnings``; else None) and
        ``facebones`` (the version).

    Raises
    ------
    FacebonesError
        Before any work: a missing input, a bad manifest, a bad batch-wide option
        (:class:`~facebones.api.ParameterError`), Ray or Blender or usd-core missing for the chosen
        engine or format, an output folder that cannot be made, a rig or the manifest that would be
        written onto an input (a head, a landmarks / expressions / audio file, an input manifest). A bad
        asset never raises: it is a ``failed`` row (a bad value in a manifest's cell is reported
        with the manifest's file and line, the asset and the column).
    Interrupted
        SIGINT or SIGTERM while the batch ran (in the main thread): the running assets finished and
        were recorded, the manifest written; a :class:`KeyboardInterrupt` (the CLI exits 130).

    Notes
    -----
    Rerunning with the same inputs resumes: assets whose input path, bytes and options are unchanged
    and whose output exists are ``skipped`` in milliseconds. Failed assets leave no file (an older
    output at their path is removed). Warnings and failures are logged (``facebones.batch``). A rig
    is recorded in the manifest before it gets its final name (the module's docstring): whatever
    stops a batch, every rig in ``out_dir`` has its row.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> bad = out / "empty.obj"; _ = bad.write_text("")
    >>> rows = facebones.batch([DEMO_MESH, bad], out / "rigs", workers=2, bones=12, clips=False)
    >>> [(pathlib.Path(r["output"]).name, r["status"], r["bones"]) for r in rows]
    [('ict_neutral.glb', 'done', 21), ('empty.glb', 'failed', None)]
    >>> rows[1]["error"].endswith("empty.obj: the file is empty")
    True
    >>> [r["status"] for r in facebones.batch([DEMO_MESH, bad], out / "rigs", bones=12, clips=False)]
    ['skipped', 'skipped']
    """
    from .api import ParameterError, _is_int
    from .engines import Stop, make_engine

    t0 = time.perf_counter()
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise ParameterError("workers", f"must be a positive integer, got {workers!r}")
    _check_common(rig_options)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FacebonesError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    out = out.resolve()
    ext = _check_format(format, out)
    inputs_list = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    assets = discover(inputs_list, out)

    defaults = _rig_defaults()
    common = {  # option files by absolute path: a cluster's workers do not share our folder
        k: str(Path(v).resolve()) if k in _FILE_OPTIONS and isinstance(v, (str, os.PathLike)) else v
        for k, v in rig_options.items()
    }
    options = [_effective(defaults, common, a.options) for a in assets]
    names = _output_names(assets, options, ext)
    partial = out / PARTIAL_DIR
    _check_sacred(inputs_list, assets, options, [out / n for n in names], out)
    eng = make_engine(engine, workers, address)  # Ray missing: an error before any work
    manifest = _Manifest(out / MANIFEST_NAME, len(assets), _read_previous(out / MANIFEST_NAME), names)
    _clear_partial(partial)  # a killed batch's temporary rigs

    jobs = []
    stop = Stop()
    bar = _progress_bar(len(assets), progress)
    try:
        for i, (a, opts, name) in enumerate(zip(assets, options, names, strict=True)):
            t = time.perf_counter()
            row = _row(str(a.input), opts, _option_files(opts), str(out / name), {})
            prev = manifest.previous[i]
            if not force and _can_skip(prev, row, retry_failed):
                kept = {k: prev.get(k) for k in ROW_FIELDS if k not in ("input", "options", "output")}
                kept.update(status="skipped", wall_s=round(time.perf_counter() - t, 3))
                if prev.get("traceback"):
                    kept["traceback"] = prev["traceback"]
                manifest.rows[i] = _row(row["input"], opts, row["option_files"], row["output"], kept)
                bar.update(1)
            else:
                job = {"index": i, "input": row["input"], "output": row["output"], "options": opts}
                job.update(partial=str(partial / name), origin=a.origin, cells=sorted(a.options))
                jobs.append(job)
                manifest.rows[i] = None
        if jobs:
            jobs.sort(key=_size, reverse=True)  # largest first: no big head left alone at the end
            try:
                partial.mkdir(exist_ok=True)
            except OSError as exc:
                raise FacebonesError(
                    f"{partial}: cannot create the batch's temporary folder ({exc.strerror})"
                ) from None
            eng.start()  # before our handlers: Ray sets its own
            with _stop_on_signals(stop), contextlib.closing(eng.run(jobs, stop=stop)) as results:
                for job, res in results:  # closed early (an error): the engine kills its workers
                    files = _option_files(job["options"])
                    row = _row(job["input"], job["options"], files, job["output"], res)
                    row = _commit(manifest, job, row)
                    _report_line(row)
                    bar.update(1)
    finally:
        bar.close()
        manifest.write()
        _clear_partial(partial)
    if stop.requested:
        done = [r for r in manifest.rows if r is not None]
        log.warning(
            "interrupted: %d of %d heads recorded in %s; rerun the same command to resume",
            len(done),
            len(assets),
            manifest.path,
        )
        raise Interrupted(done, stop.signum)
    rows = [r for r in manifest.rows if r is not None]
    n_fail = sum(1 for r in rows if r["error"])
    log.info(
        "%d heads: %d done, %d skipped, %d failed in %.1f s (%s); manifest %s",
        len(rows),
        sum(r["status"] == "done" for r in rows),
        sum(r["status"] == "skipped" for r in rows),
        n_fail,
        time.perf_counter() - t0,
        eng.describe(),
        manifest.path,
    )
    return rows


def _size(job: dict) -> int:
    try:
        return os.stat(job["input"]).st_size
    except OSError:
        return 0


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, progress: bool | None):
    """A tqdm bar with ETA on stderr (None: only on a terminal); log lines are printed above it."""
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress or total == 0:
        return _NoBar()
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    bar = tqdm(total=total, unit="head", desc="batch", file=sys.stderr, dynamic_ncols=True)
    redirect = logging_redirect_tqdm(tqdm_class=tqdm)  # the root logger's console handlers
    redirect.__enter__()
    close = bar.close

    def _close() -> None:
        redirect.__exit__(None, None, None)
        close()

    bar.close = _close
    return bar
