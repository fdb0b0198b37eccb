"""``facebones view RIG.glb``: a local three.js page that plays the rig's clips and poses.

The page lists the clips (play once / loop), blends emotion, action-unit and other single-apex clips
rest → apex with sliders, and, when the rig's mesh has morph targets (``mesh.extras.targetNames``,
e.g. the 52 ARKit shapes), shows one slider per target name that sets that target's
``morphTargetInfluences`` (0 → 1) on every primitive; "reset pose" returns clips and shapes to rest.

:func:`serve` starts a :class:`http.server.ThreadingHTTPServer` on the loopback interface in a
daemon thread and returns it with the page's URL. It serves

* ``/`` and the static files of ``facebones/viewer/`` (``index.html``, ``viewer.js``, ``viewer.css``),
* ``/rig.glb``: the rig, read from disk on every request (reload the page after re-rigging),
* ``/three/…``: the installed npm package ``three`` (``tools/node_modules/three`` of the repo, or
  the folder named by the environment variable ``FACEBONES_THREE``); the page's import map points
  ``three`` and ``three/addons/`` there. Nothing is fetched from the network.

Paths outside these folders are refused (404), and so is any host that is not a loopback address.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import sys
import threading
import webbrowser
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from .errors import FacebonesError

__all__ = ["serve", "find_three", "add_view_arguments", "main_view", "VIEWER_DIR", "MIME_TYPES"]

VIEWER_DIR = Path(__file__).resolve().parent / "viewer"
REPO_THREE = Path(__file__).resolve().parents[1] / "tools" / "node_modules" / "three"
MIME_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".bin": "application/octet-stream",
    ".wasm": "application/wasm",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".svg": "image/svg+xml",
    ".map": "application/json",
}
_THREE_FILES = ("build/three.module.js", "examples/jsm/loaders/GLTFLoader.js")


def find_three() -> Path:
    """The folder of the npm package ``three`` (the one holding ``build/three.module.js``).

    ``FACEBONES_THREE`` wins when set; else ``tools/node_modules/three`` next to the package.

    Raises
    ------
    FacebonesError
        If no complete copy is found (run ``scripts/setup.sh``, which runs ``npm ci`` in ``tools/``).
    """
    env = os.environ.get("FACEBONES_THREE")
    cand = Path(env).expanduser() if env else REPO_THREE
    if all((cand / f).is_file() for f in _THREE_FILES):
        return cand.resolve()
    where = f"FACEBONES_THREE={env}" if env else str(cand)
    raise FacebonesError(
        f"three.js not found at {where} (needs {' and '.join(_THREE_FILES)}); run scripts/setup.sh "
        "(npm ci in tools/) or set FACEBONES_THREE to an installed node_modules/three folder"
    )


def _check_glb(glb_path) -> Path:
    p = Path(glb_path)
    if not p.is_file():
        raise FacebonesError(f"{p}: no such file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise FacebonesError(f"{p}: cannot read ({exc.strerror})") from None
    if head != b"glTF":
        raise FacebonesError(f"{p}: not a GLB file (missing 'glTF' magic); give a rig from `facebones rig`")
    return p.resolve()


def _check_host(host: str) -> None:
    if host == "localhost":
        return
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise FacebonesError(f"--host {host!r}: the viewer only listens on loopback (127.0.0.1, ::1)")


def _inside(root: Path, rel: str) -> Path | None:
    """``root / rel`` if it is a file inside ``root`` (no ``..`` escapes, no symlinks out)."""
    try:
        p = (root / rel).resolve()
    except (OSError, ValueError):
        return None
    if p != root and root not in p.parents:
        return None
    return p if p.is_file() else None


def _make_handler(glb: Path, three: Path, viewer: Path):
    class Handler(BaseHTTPRequestHandler):
        server_version = "facebones-view"
        protocol_version = "HTTP/1.1"

        def log_message(self, format, *args):  # noqa: A002 - quiet: the CLI prints the URL only
            pass

        def _resolve(self) -> Path | None:
            path = unquote(urlsplit(self.path).path)
            if path in ("/", "/index.html"):
                return viewer / "index.html"
            if path == "/rig.glb":
                return glb
            if path.startswith("/three/"):
                return _inside(three, path[len("/three/") :])
            if path.count("/") == 1:  # flat static folder
                return _inside(viewer, path[1:])
            return None

        def _send(self, body: bool) -> None:
            if unquote(urlsplit(self.path).path) == "/favicon.ico":
                self.send_response(HTTPStatus.NO_CONTENT)
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            p = self._resolve()
            data = None
            if p is not None:
                try:
                    data = p.read_bytes()
                except OSError:
                    data = None
            if data is None:
                msg = b"not found\n"
                self.send_response(HTTPStatus.NOT_FOUND)
                self.send_header("Content-Type", "text/plain; charset=utf-8")
                self.send_header("Content-Length", str(len(msg)))
                self.end_headers()
                if body:
                    self.wfile.write(msg)
                return
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", MIME_TYPES.get(p.suffix.lower(), "application/octet-stream"))
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            if body:
                try:
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        def do_GET(self):  # noqa: N802 - http.server's naming
            self._send(True)

        def do_HEAD(self):  # noqa: N802
            self._send(False)

    return Handler


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True


class _Server6(_Server):
    address_family = socket.AF_INET6


def serve(glb_path, host: str = "127.0.0.1", port: int = 0, open_browser: bool = True):
    """Serve the viewer for one rig on loopback, in a background thread.

    Parameters
    ----------
    glb_path : str or path-like
        A skinned GLB (``facebones rig`` output).
    host : str
        A loopback address (default ``127.0.0.1``).
    port : int
        TCP port; 0 picks a free one.
    open_browser : bool
        Open the page in the default browser.

    Returns
    -------
    server : http.server.ThreadingHTTPServer
        Running; stop it with ``server.shutdown(); server.server_close()``.
    url : str
        The page, e.g. ``http://127.0.0.1:8765/``.

    Raises
    ------
    FacebonesError
        Missing or non-GLB input, a non-loopback host, three.js not installed, or a port in use.
    """
    glb = _check_glb(glb_path)
    _check_host(host)
    three = find_three()
    if not (VIEWER_DIR / "index.html").is_file():
        raise FacebonesError(f"{VIEWER_DIR}: the viewer files are missing; reinstall facebones")
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise FacebonesError(f"--port must be between 0 and 65535, got {port!r}")
    cls = _Server6 if ":" in host else _Server
    try:
        server = cls((host, port), _make_handler(glb, three, VIEWER_DIR))
    except OSError as exc:
        raise FacebonesError(f"cannot listen on {host}:{port} ({exc.strerror}); try another --port") from None
    bound = server.server_address[1]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{bound}/"
    t = threading.Thread(target=server.serve_forever, name="facebones-view", daemon=True)
    t.start()
    server.thread = t  # type: ignore[attr-defined]
    server.url = url  # type: ignore[attr-defined]
    if open_browser:
        try:
            webbrowser.open(url)
        except Exception:  # noqa: BLE001 - no browser is fine; the URL is printed
            pass
    return server, url


def add_view_arguments(p) -> None:
    """Arguments of ``facebones view`` on an :mod:`argparse` (sub)parser."""
    p.add_argument("input", help="a rig .glb (from facebones rig)")
    p.add_argument("--port", type=int, default=0, help="TCP port (default: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="loopback address to listen on (default 127.0.0.1)")
    p.add_argument("--no-open", action="store_true", help="print the URL only; do not open a browser")


def main_view(args, stop: threading.Event | None = None) -> int:
    """``facebones view``: serve until Ctrl-C (or until ``stop`` is set). Returns 0.

    ``args`` needs ``input``, and optionally ``port``, ``host``, ``no_open``.
    """
    server, url = serve(
        args.input,
        host=getattr(args, "host", "127.0.0.1"),
        port=getattr(args, "port", 0) or 0,
        open_browser=not getattr(args, "no_open", False),
    )
    sys.stdout.write(f"facebones view: {url}  (serving {args.input}; Ctrl-C to stop)\n")
    sys.stdout.flush()
    stop = stop or threading.Event()
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        sys.stdout.write("facebones view: stopped\n")
    finally:
        server.shutdown()
        server.server_close()
    return 0
