"""``facebones view RIG.glb``: a local three.js page that plays the rig's clips and poses.

The page lists the clips (play once / loop), blends emotion, action-unit and other single-apex clips
rest → apex with sliders, and, when the rig's mesh has morph targets (``mesh.extras.targetNames``,
e.g. the 52 ARKit shapes), shows one slider per target name that sets that target's
``morphTargetInfluences`` (0 → 1) on every primitive; "reset pose" returns clips and shapes to rest.

A character rigged by ``facebones rig`` (several skinned meshes, the input's animations, face bones
named ``facebones_…``) gets two clip lists: **body clips**, the animations that animate no
``facebones_`` node (the input's own: the robot's ``Dance``, the fox's ``AnimalArmature|Walk``), and
**face clips**, those that do (the ones facebones added, which animate face bones only). One clip of
each list plays at a time, each on its own action of one ``AnimationMixer``, so a body clip and an
emotion play together; the pose sliders are the face clips'. A "face" button frames the head. A head
rig (no ``facebones_`` node) keeps one list, one clip at a time.

:func:`serve` starts a :class:`http.server.ThreadingHTTPServer` on the loopback interface in a
daemon thread and returns it with the page's URL. It serves

* ``/`` and the static files of ``facebones/viewer/`` (``index.html``, ``viewer.js``, ``viewer.css``),
* ``/rig.glb``: the rig, read from disk on every request (reload the page after re-rigging),
* ``/audio``: with ``serve(audio=…)`` (``--audio FILE``), that one recording, read-only (single byte
  ranges answered with 206, so the page's ``<audio>`` element can seek); without it, 404,
* ``/view.json``: what the page is to show besides the rig: ``{"audio": "/audio" or null, "clip":
  the clip the recording drives or null}``,
* ``/three/…``: the installed npm package ``three`` (``tools/node_modules/three`` of the repo, or
  the folder named by the environment variable ``FACEBONES_THREE``); the page's import map points
  ``three`` and ``three/addons/`` there. Nothing is fetched from the network.

With a recording the page shows an ``<audio controls>`` element and the clip ``clip`` (default
``speech``, the clip ``facebones speak`` appends) follows it: every frame the clip's action time is
set from ``audio.currentTime``, so play, pause and seeking the audio move the face with it.

Paths outside these folders are refused (404), and so is any ``--host`` that is not a loopback
address. The server is hardened against other programs on the same machine and web pages in the
user's browser:

* **Host check** (DNS rebinding): a request is answered only when its ``Host`` header is exactly
  ``127.0.0.1:PORT``, ``localhost:PORT``, ``[::1]:PORT`` or the address the server listens on, with
  the server's own port (:func:`allowed_hosts`; compared case-insensitively). Anything else, a
  missing or repeated ``Host`` header, or an absolute-form request target gets **403** with a short
  plain-text body and the connection is closed. So a page on ``evil.example`` whose name is rebound
  to 127.0.0.1 cannot read the rig.
* **Methods**: ``GET`` and ``HEAD`` only; any other method gets **405 Method Not Allowed** with
  ``Allow: GET, HEAD`` (and the connection is closed, since an unread request body may follow).
* **Timeouts and limits**: every connection has a socket timeout (:data:`CONNECTION_TIMEOUT`, 10 s;
  ``serve(timeout=…)``), so an idle keep-alive or half-open connection, or a client that stops in
  the middle of a request, is closed when a read or write waits longer than that. Each connection
  runs in a daemon thread; at most :data:`MAX_CONNECTIONS` are served at once (``serve(
  max_connections=…)``) and further ones get an immediate **503** instead of a thread. The listen
  backlog is :data:`REQUEST_QUEUE_SIZE` (the kernel caps it at ``net.core.somaxconn``), so a burst
  of hundreds of simultaneous connections waits in the queue instead of timing out.
"""

from __future__ import annotations

import ipaddress
import json
import os
import socket
import sys
import threading
import webbrowser
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from .constants import DEFAULT_SPEECH_CLIP
from .errors import FacebonesError

__all__ = [
    "serve",
    "find_three",
    "allowed_hosts",
    "add_view_arguments",
    "main_view",
    "VIEWER_DIR",
    "MIME_TYPES",
    "CONNECTION_TIMEOUT",
    "MAX_CONNECTIONS",
    "REQUEST_QUEUE_SIZE",
    "ALLOWED_METHODS",
    "AUDIO_PATH",
    "AUDIO_TYPES",
]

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
#: The one URL of the recording given with ``--audio`` (its name never reaches the page).
AUDIO_PATH = "/audio"
#: The page's settings (:func:`serve`'s ``audio`` and ``clip``).
CONFIG_PATH = "/view.json"
#: Recordings the viewer serves, by suffix: the containers browsers' ``<audio>`` plays (WHATWG HTML
#: media elements; MIME types of RFC 2361 / IANA's media-type registry).
AUDIO_TYPES = {
    ".wav": "audio/wav",
    ".flac": "audio/flac",
    ".ogg": "audio/ogg",
    ".oga": "audio/ogg",
    ".opus": "audio/ogg",
    ".mp3": "audio/mpeg",
    ".m4a": "audio/mp4",
    ".webm": "audio/webm",
}

#: Seconds a connection may wait for the client (one read or one complete write) before it is closed.
CONNECTION_TIMEOUT = 10.0
#: Connections served at once (one thread each); more get an immediate 503. Well above what a
#: browser opens (about 6 per host) and above a flood of a few hundred half-open sockets.
MAX_CONNECTIONS = 512
#: ``listen()`` backlog; the kernel caps it at ``net.core.somaxconn``.
REQUEST_QUEUE_SIZE = max(128, socket.SOMAXCONN)
#: The only methods answered; the rest get 405 with ``Allow: GET, HEAD``.
ALLOWED_METHODS = ("GET", "HEAD")
#: Host names a browser may put in the ``Host`` header (with the server's port) besides the bound address.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
_BUSY_BODY = b"too many connections; retry\n"
_BUSY = (
    b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
    b"Content-Length: %d\r\nRetry-After: 1\r\nConnection: close\r\n\r\n%s" % (len(_BUSY_BODY), _BUSY_BODY)
)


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


def _check_audio(audio_path) -> Path:
    p = Path(audio_path)
    if p.suffix.lower() not in AUDIO_TYPES:
        raise FacebonesError(f"--audio {p}: not a recording the browser plays; give {', '.join(AUDIO_TYPES)}")
    if not p.is_file():
        raise FacebonesError(f"--audio {p}: no such file; give the recording the clip was made from")
    try:
        with open(p, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise FacebonesError(f"--audio {p}: cannot read ({exc.strerror})") from None
    return p.resolve()


def _byte_range(header: str | None, size: int) -> tuple[int, int] | None | bool:
    """The one byte range ``[start, end]`` (inclusive) a ``Range`` header asks of ``size`` bytes
    (RFC 9110 §14.1.2: ``bytes=A-B``, ``bytes=A-``, ``bytes=-N``); None to send the whole file (no
    header, another unit or several ranges, which a server may ignore); False if unsatisfiable (416)."""
    if not header:
        return None
    unit, _, spec = header.strip().partition("=")
    if unit.strip().lower() != "bytes" or "," in spec:
        return None
    first, dash, last = spec.strip().partition("-")
    if not dash or not (first + last).isdigit():
        return False
    if not first:  # the last N bytes
        n = int(last)
        return (max(0, size - n), size - 1) if n > 0 and size > 0 else False
    start = int(first)
    end = min(int(last), size - 1) if last else size - 1
    return (start, end) if start <= end and start < size else False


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


def allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The ``Host`` header values the viewer answers, lower case.

    Parameters
    ----------
    host : str
        The address the server listens on (as given to :func:`serve`, e.g. ``127.0.0.1``, ``::1``).
    port : int
        The bound TCP port.

    Returns
    -------
    frozenset of str
        ``127.0.0.1:PORT``, ``localhost:PORT``, ``[::1]:PORT`` and ``host:PORT`` (IPv6 in brackets).
        Browsers always send the port for a port other than 80, so the forms without it are not
        accepted.
    """
    shown = f"[{host}]" if ":" in host else host
    return frozenset(f"{name}:{port}".lower() for name in (*LOOPBACK_NAMES, shown))


def _make_handler(
    glb: Path,
    three: Path,
    viewer: Path,
    hosts: frozenset[str],
    conn_timeout: float,
    audio: Path | None = None,
    clip: str | None = None,
):
    config = json.dumps({"audio": AUDIO_PATH if audio else None, "clip": clip if audio else None}).encode()
    types = {**MIME_TYPES, **AUDIO_TYPES}

    class Handler(BaseHTTPRequestHandler):
        server_version = "facebones-view"
        protocol_version = "HTTP/1.1"
        timeout = conn_timeout  # StreamRequestHandler.setup: connection.settimeout(timeout)

        def log_message(self, format, *args):  # noqa: A002 - quiet: the CLI prints the URL only
            pass

        def _refuse(self, status: HTTPStatus, msg: str, headers: dict | None = None) -> None:
            """A short plain-text answer; the connection is closed after it."""
            data = msg.encode() + b"\n"
            self.close_connection = True
            self.send_response(status)
            for key, value in (headers or {}).items():
                self.send_header(key, value)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Connection", "close")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(data)

        def _host_ok(self) -> bool:
            if not self.path.startswith("/"):  # absolute-form or "*": a Host of its own
                return False
            values = self.headers.get_all("Host") or []
            return len(values) == 1 and values[0].strip().lower() in hosts

        def parse_request(self) -> bool:
            # Runs before the do_* dispatch: refuse foreign hosts (403), then other methods (405).
            if not super().parse_request():
                return False
            if not self._host_ok():
                self._refuse(HTTPStatus.FORBIDDEN, "forbidden: unknown Host header (facebones view)")
                return False
            if self.command not in ALLOWED_METHODS:
                allow = ", ".join(ALLOWED_METHODS)
                self._refuse(
                    HTTPStatus.METHOD_NOT_ALLOWED, f"method not allowed; use {allow}", {"Allow": allow}
                )
                return False
            return True

        def _resolve(self) -> Path | None:
            path = unquote(urlsplit(self.path).path)
            if path in ("/", "/index.html"):
                return viewer / "index.html"
            if path == "/rig.glb":
                return glb
            if path == AUDIO_PATH:
                return audio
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
            if unquote(urlsplit(self.path).path) == CONFIG_PATH:
                p, data = Path(CONFIG_PATH), config
            else:
                p, data = self._resolve(), None
            if p is not None and data is None:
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
            size = len(data)
            span = _byte_range(self.headers.get("Range"), size)
            if span is False:
                self._refuse(
                    HTTPStatus.REQUESTED_RANGE_NOT_SATISFIABLE,
                    "range not satisfiable",
                    {"Content-Range": f"bytes */{size}"},
                )
                return
            if span is None:
                self.send_response(HTTPStatus.OK)
            else:
                self.send_response(HTTPStatus.PARTIAL_CONTENT)
                self.send_header("Content-Range", f"bytes {span[0]}-{span[1]}/{size}")
                data = data[span[0] : span[1] + 1]
            self.send_header("Content-Type", types.get(p.suffix.lower(), "application/octet-stream"))
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Accept-Ranges", "bytes")
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            if body:
                try:
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError, TimeoutError):
                    self.close_connection = True

        def do_GET(self):  # noqa: N802 - http.server's naming
            self._send(True)

        def do_HEAD(self):  # noqa: N802
            self._send(False)

    return Handler


class _Server(ThreadingHTTPServer):
    """One daemon thread per connection, at most ``max_connections`` at once, a deep backlog."""

    daemon_threads = True
    block_on_close = False
    allow_reuse_address = True
    request_queue_size = REQUEST_QUEUE_SIZE

    def __init__(self, address, handler, max_connections: int = MAX_CONNECTIONS):
        self._slots = threading.BoundedSemaphore(max_connections)
        super().__init__(address, handler)

    def process_request(self, request, client_address):
        if not self._slots.acquire(blocking=False):
            self._busy(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            raise  # _handle_request_noblock closes the socket

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def _busy(self, request) -> None:
        """Answer 503 without a thread (never blocks the accept loop) and close."""
        try:
            request.setblocking(False)
            request.send(_BUSY)
        except OSError:
            pass
        self.shutdown_request(request)

    def handle_error(self, request, client_address):
        # A client that resets or times out is not an error worth a traceback on stderr.
        if isinstance(sys.exc_info()[1], OSError):
            return
        super().handle_error(request, client_address)


class _Server6(_Server):
    address_family = socket.AF_INET6


def serve(
    glb_path,
    host: str = "127.0.0.1",
    port: int = 0,
    open_browser: bool = True,
    *,
    timeout: float = CONNECTION_TIMEOUT,
    max_connections: int = MAX_CONNECTIONS,
    audio=None,
    clip: str | None = None,
):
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
    timeout : float
        Seconds a connection may wait for the client before it is closed (:data:`CONNECTION_TIMEOUT`).
    max_connections : int
        Connections served at once; more get 503 (:data:`MAX_CONNECTIONS`).
    audio : str or path-like, optional
        A recording (:data:`AUDIO_TYPES`) served at :data:`AUDIO_PATH`: the page shows an ``<audio
        controls>`` element and the clip ``clip`` follows its time (play, pause, seek).
    clip : str, optional
        The clip the recording drives (only with ``audio``); default: ``speech`` when the rig has it
        (:data:`facebones.constants.DEFAULT_SPEECH_CLIP`, the clip ``facebones speak`` appends).

    Returns
    -------
    server : http.server.ThreadingHTTPServer
        Running; stop it with ``server.shutdown(); server.server_close()``.
    url : str
        The page, e.g. ``http://127.0.0.1:8765/``.

    Raises
    ------
    FacebonesError
        Missing or non-GLB input, a missing or unplayable ``audio``, ``clip`` without ``audio``, a
        non-loopback host, three.js not installed, a port in use, or a non-positive ``timeout`` /
        ``max_connections``.

    Examples
    --------
    >>> from facebones import view
    >>> server, url = view.serve("rig.glb", audio="line.wav", open_browser=False)  # doctest: +SKIP
    >>> server.shutdown(); server.server_close()  # doctest: +SKIP
    """
    glb = _check_glb(glb_path)
    sound = _check_audio(audio) if audio is not None else None
    if clip is not None and (sound is None or not str(clip).strip()):
        raise FacebonesError(
            "--clip names the clip the recording drives: give it with --audio FILE, and a non-empty name"
        )
    follow = None if sound is None else DEFAULT_SPEECH_CLIP if clip is None else str(clip)
    _check_host(host)
    three = find_three()
    if not (VIEWER_DIR / "index.html").is_file():
        raise FacebonesError(f"{VIEWER_DIR}: the viewer files are missing; reinstall facebones")
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise FacebonesError(f"--port must be between 0 and 65535, got {port!r}")
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise FacebonesError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if not (isinstance(max_connections, int) and max_connections > 0):
        raise FacebonesError(f"max_connections must be a positive integer, got {max_connections!r}")
    cls = _Server6 if ":" in host else _Server
    try:
        server = cls((host, port), BaseHTTPRequestHandler, max_connections=max_connections)
    except OSError as exc:
        raise FacebonesError(f"cannot listen on {host}:{port} ({exc.strerror}); try another --port") from None
    bound = server.server_address[1]
    # the handler needs the bound port (port 0 picks one) for its Host check; nothing is served yet
    server.RequestHandlerClass = _make_handler(
        glb, three, VIEWER_DIR, allowed_hosts(host, bound), timeout, sound, follow
    )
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
    p.add_argument(
        "--audio",
        metavar="FILE",
        help="a recording (.wav, .flac, .ogg, .mp3, ...) to play in the page; the clip follows its time",
    )
    p.add_argument(
        "--clip",
        metavar="NAME",
        help="the clip the --audio recording drives (default: speech, the clip facebones speak adds)",
    )


def main_view(args, stop: threading.Event | None = None) -> int:
    """``facebones view``: serve until Ctrl-C (or until ``stop`` is set). Returns 0.

    ``args`` needs ``input``, and optionally ``port``, ``host``, ``no_open``, ``audio``, ``clip``.
    """
    audio = getattr(args, "audio", None)
    server, url = serve(
        args.input,
        host=getattr(args, "host", "127.0.0.1"),
        port=getattr(args, "port", 0) or 0,
        open_browser=not getattr(args, "no_open", False),
        audio=audio,
        clip=getattr(args, "clip", None),
    )
    with_audio = f" with {audio}" if audio else ""
    sys.stdout.write(f"facebones view: {url}  (serving {args.input}{with_audio}; Ctrl-C to stop)\n")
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
