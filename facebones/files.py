"""Writing files safely: the one atomic writer, and the guard that keeps every input unwritten.

Every writer of the package goes through :class:`atomic_path` (temporary file in the destination
folder, renamed into place on success), so a failed run never leaves a partial output and an old
file stays whole until its replacement is complete. :func:`refuse_overwrite` compares outputs with
inputs by inode before any work; :func:`os_fault` turns a system fault (a full disk, a quota, a
read-only or vanished folder) into the user's one-line error.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from .errors import FacebonesError

__all__ = [
    "atomic_path",
    "write_bytes",
    "write_text",
    "check_writable",
    "refuse_overwrite",
    "same_file",
    "os_fault",
    "OS_FAULTS",
]


#: errno → what it means for the user (a system fault, not a bug: one line, exit 2).
OS_FAULTS = {
    errno.ENOSPC: "no space left on the device; free some space or write elsewhere",
    errno.EDQUOT: "disk quota exceeded; free some space or write elsewhere",
    errno.EROFS: "the file system is read-only; write elsewhere",
    errno.EACCES: "permission denied; check the permissions of the file and its folder",
    errno.EPERM: "operation not permitted; check the permissions of the file and its folder",
    errno.EFBIG: "the file is too large for this file system or the file-size limit; write elsewhere",
    errno.ENOENT: "the file or its folder is gone (removed while facebones ran?); check the path and rerun",
    errno.ENOTDIR: "a part of the path is not a folder; check the path",
    errno.EISDIR: "is a folder; give a file name",
    errno.ENAMETOOLONG: "the file name is too long; choose a shorter one",
    errno.EIO: "input/output error on the device; check the disk",
    errno.EMFILE: "too many open files; raise the limit (ulimit -n) or rig fewer at once",
}


#: What a failed probe file in an existing folder can mean in words of its own; others: "cannot create".
PROBE_FAULTS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM)


def os_fault(
    exc: OSError, path: str | os.PathLike | None = None, verb: str = "cannot write"
) -> FacebonesError | None:
    """The one-line error for a system fault (:data:`OS_FAULTS`), or None when ``exc`` is not one.

    Parameters
    ----------
    exc : OSError
    path : path-like, optional
        The file concerned (default: the exception's own ``filename``).
    verb : str
        What failed, ``"cannot write"`` or ``"cannot read"``.

    Examples
    --------
    >>> import errno
    >>> e = os_fault(OSError(errno.EROFS, "Read-only file system"), "out/rig.glb")
    >>> print(e)
    out/rig.glb: cannot write (Read-only file system): the file system is read-only; write elsewhere
    """
    advice = OS_FAULTS.get(getattr(exc, "errno", None))
    if advice is None:
        return None
    where = path if path is not None else (exc.filename or "output")
    return FacebonesError(f"{where}: {verb} ({exc.strerror or os.strerror(exc.errno)}): {advice}")


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True if ``a`` and ``b`` name one file: the same inode (hard links, symlinks) or the same real path."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def refuse_overwrite(outputs: dict, inputs: dict, *, allow: tuple = ()) -> None:
    """Refuse, before any work, an output that is an input or another output.

    Parameters
    ----------
    outputs, inputs : dict of str → path or None
        Option name (``"-o"``, ``"--report"``, ``"input"``, ``"--landmarks"``) → path; None entries
        are ignored. Paths are compared by :func:`same_file`, so ``head.glb``, ``./x/../head.glb``,
        a symlink and a hard link to it are one file.
    allow : tuple of (str, str)
        ``(output option, input option)`` pairs allowed to be one file (an explicit in-place edit).

    Raises
    ------
    FacebonesError
        Naming both options and the path.

    Examples
    --------
    >>> try:
    ...     refuse_overwrite({"-o": "head.obj"}, {"input": "./head.obj"})
    ... except FacebonesError as e:
    ...     print(str(e)[:43])
    -o head.obj is the same file as input ./hea
    """
    outs = [(k, v) for k, v in outputs.items() if v is not None]
    for i, (opt, out) in enumerate(outs):
        for what, src in inputs.items():
            if src is not None and (opt, what) not in allow and same_file(out, src):
                raise FacebonesError(
                    f"{opt} {out} is the same file as {what} {src}; inputs are never overwritten: "
                    "choose another output path"
                )
        for opt2, out2 in outs[i + 1 :]:
            if same_file(out, out2):
                raise FacebonesError(f"{opt} and {opt2} are one file ({out}); give each its own path")


def _check_target(out: Path) -> None:
    """An existing output must be a regular file: never a folder, a device, a pipe or a socket."""
    if out.is_dir():
        raise FacebonesError(f"{out}: is a folder; give an output file name")
    if out.exists() and not out.is_file():
        raise FacebonesError(
            f"{out}: is not a regular file (a device, pipe or socket); give an output file name"
        )


def check_writable(path: str | os.PathLike) -> None:
    """Fail now, before any work, if ``path`` cannot be written: folder missing, not writable, full.

    Creates and removes an empty temporary file in the folder (``os.access`` says yes to root on
    read-only and pseudo file systems such as ``/proc``).

    Raises
    ------
    FacebonesError
        Naming the path and the cause.
    """
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise FacebonesError(f"{out}: the output folder {folder} does not exist; create it first")
    _check_target(out)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".probe", dir=folder)
    except OSError as exc:
        fault = os_fault(exc, out) if exc.errno in PROBE_FAULTS else None
        raise fault or FacebonesError(
            f"{out}: cannot create a file in {folder} ({exc.strerror}); choose another output path"
        ) from None
    os.close(fd)
    os.unlink(tmp)


class atomic_path:
    """Context manager yielding a temporary path next to ``path``; renamed into place on success.

    The one atomic writer of the package (meshes, GLB, PNG and figures, video, USD, FBX).
    On an exception the temporary file is removed and ``path`` is left untouched; an
    :class:`OSError` that is the user's (a full disk, a quota, a read-only or vanished folder:
    :data:`OS_FAULTS`) becomes a one-line :class:`~facebones.errors.FacebonesError`.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its folder must exist and be writable.
    suffix : str, default ".tmp"
        Ending of the temporary file's name, for writers that pick a format by extension
        (USD: ``atomic_path(p, suffix=".usdc")``).
    """

    def __init__(self, path: str | os.PathLike, suffix: str = ".tmp"):
        self.path = Path(path)
        self.suffix = suffix

    def __enter__(self) -> str:
        folder = self.path.parent if str(self.path.parent) else Path(".")
        if not folder.is_dir():
            raise FacebonesError(f"{self.path}: the output folder {folder} does not exist; create it first")
        _check_target(self.path)
        try:
            fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=self.suffix, dir=folder)
        except OSError as exc:
            raise os_fault(exc, self.path) or FacebonesError(
                f"{self.path}: cannot write here ({exc.strerror}); choose another output path"
            ) from None
        os.close(fd)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                mask = os.umask(0)
                os.umask(mask)
                os.chmod(self.tmp, 0o666 & ~mask)  # mkstemp makes 0600 files; outputs get the usual mode
                os.replace(self.tmp, self.path)
                return False
            except OSError as err:
                exc = err
        try:
            os.unlink(self.tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            fault = os_fault(exc, self.path)
            if fault is not None:
                raise fault from None
            if exc_type is None:
                raise exc
        return False


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file + rename)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))
