"""The station's web server: aiohttp in a thread of its own, with its own event loop, between the browsers and the
`StationHub`. The game never waits on it: the server reads the hub's latest snapshot, encodes it once per new
snapshot and offers it to every browser through a slot of one (a browser that stops reading misses frames, counted,
and one whose send stalls is dropped).

    hub = StationHub()
    server = StationServer(hub, data_dir=data_dir, store=ProfileStore(data_dir), patient="P-0042")
    server.start()                       # returns once listening
    if server.secret_created:
        print("station secret (shown once):", server.secret_created)
    print("station at", server.url)      # http://127.0.0.1:8765
    ...
    server.stop()

Routes: ``/login`` (GET the form, POST name + secret), ``/logout`` (POST), ``/`` (the live page), ``/ws`` (the
websocket), ``/api/sessions`` (the patient's sessions), ``/report`` (the progress report), ``/static/*``. Without a
valid session a page redirects to ``/login`` and ``/ws`` and ``/api/*`` answer 401: never data.
"""
from __future__ import annotations

import asyncio
import html
import importlib
import json
import math
import socket
import ssl
import tempfile
import threading
import time
import uuid
from collections import OrderedDict, deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aiohttp import WSCloseCode, WSMsgType, web

from profiles.store import ProfileStore
from station.auth import COOKIE, LoginThrottle, SecretChecker, SecretError, Session, SessionManager, ensure_secret
from station.commands import CONTROL, CommandError, parse
from station.hub import StationHub
from station.lock import ControlLock
from station.tls import TlsConfig, require_tls, server_context

STATIC = Path(__file__).resolve().parent / "static"
#: Pages and scripts come from this server only; nothing inline runs (the pages have no inline script or style).
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
       "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
#: The progress report is profiles.report's own HTML: its style is inline, its charts data: images, no script.
REPORT_CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'; base-uri 'none'"
CLOSE_EXPIRED = 4401            # the websocket's close code for "your session ended": the page goes to /login
HEARTBEAT_S = 3.0               # how often the page says it is still there
MAX_CONTROL_MESSAGES = 64       # replies/errors/lock news waiting for one browser; the oldest goes first
MAX_PENDING_COMMANDS = 1024     # command ids waiting for the game's reply (for routing it back)
MAX_DROPPED_KEPT = 16           # the counters of the last browsers dropped as stalled, for `stats`
REPORT_CACHE_S = 30.0
#: What may be in flight to one browser, at three layers: the kernel's send buffer (Linux doubles the figure; left
#: alone it autotunes up to megabytes), asyncio's write buffer (where sending waits) and aiohttp's websocket writer
#: (which only waits every `WRITER_LIMIT_BYTES`; its own default is 256 KiB). Updates are small (a few kB) and only
#: the latest matters: big buffers would hold tens of seconds of stale snapshots for a tablet whose Wi-Fi faded
#: (shown late when it comes back) and hide the stall from the send timeout until they filled. These carry 30 updates
#: a second on any LAN (the kernel's 64 KiB per round trip is megabytes a second at Wi-Fi's milliseconds), and a
#: stall reaches the sender within a second or two: the slot of one then skips frames (counted) and the send timeout
#: drops the browser.
SEND_BUFFER_BYTES = 32 * 1024
WRITER_LIMIT_BYTES = 16 * 1024

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


@dataclass
class Client:
    """One open websocket and what the server counts for it."""
    id: str
    ws: web.WebSocketResponse
    session: Session
    token: str
    transport: asyncio.Transport | None = None
    slot: str | None = None                  # the newest snapshot message not yet sent (at most one)
    control: deque[str] = field(default_factory=lambda: deque(maxlen=MAX_CONTROL_MESSAGES))
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0                            # snapshot messages sent
    skipped: int = 0                         # snapshots replaced before this browser took them
    dropped_control: int = 0                 # control messages pushed out of a full queue
    errors: int = 0                          # invalid messages from this browser
    commands: int = 0                        # commands forwarded to the game
    closed_reason: str = ""
    opened_s: float = 0.0                    # on the server's clock
    sequence: int = -1                       # of the newest snapshot offered (never the same one twice)

    def offer(self, sequence: int, message: str) -> None:
        if sequence <= self.sequence:
            return
        self.sequence = sequence
        if self.slot is not None:
            self.skipped += 1
        self.slot = message
        self.wake.set()

    def tell(self, message: dict[str, Any]) -> None:
        if len(self.control) == self.control.maxlen:
            self.dropped_control += 1
        self.control.append(json.dumps(message))
        self.wake.set()

    def counters(self) -> dict[str, Any]:
        return {"id": self.id, "name": self.session.name, "sent": self.sent, "skipped": self.skipped,
                "dropped_control": self.dropped_control, "errors": self.errors, "commands": self.commands,
                "queued_control": len(self.control), "slot_full": self.slot is not None}


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities as null (JSON has neither); only used when plain encoding refused."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _plain(value: Any) -> Any:
    """JSON for what json does not know (a numpy number or array slipped into a snapshot)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def encode_snapshot(sequence: int, snapshot: dict[str, Any]) -> tuple[str, bool]:
    """The websocket message for one snapshot and whether non-finite numbers had to be replaced."""
    try:
        body = json.dumps(snapshot, separators=(",", ":"), allow_nan=False, default=_plain)
        repaired = False
    except ValueError:
        body = json.dumps(_finite(snapshot), separators=(",", ":"), allow_nan=False, default=_plain)
        repaired = True
    return f'{{"type":"snapshot","seq":{sequence},"snapshot":{body}}}', repaired


class Deadlines:
    """Ticks on fixed deadlines of the monotonic clock: tick k is due at ``start + k * period``, whatever each tick's
    work took (sleeping a full period after the work would run slow: 30 Hz became ~25). A tick that comes late runs
    at once; the deadlines it overran entirely are skipped and counted, never made up in a burst (a browser wants the
    latest snapshot, not several at once).

    >>> now = [0.0]
    >>> ticks = Deadlines(0.1, clock=lambda: now[0])
    >>> ticks.wait_s()                    # the first tick is due one period after the start
    0.1
    >>> now[0] = 0.13; round(ticks.wait_s(), 3)     # that tick's work took 30 ms: the next is due at 0.2
    0.07
    >>> now[0] = 0.45; ticks.wait_s(), ticks.skipped    # stalled past 0.3 and 0.4: run now (as 0.4's), skip 0.3
    (0.0, 1)
    >>> now[0] = 0.46; round(ticks.wait_s(), 3)     # back on the grid: due at 0.5
    0.04
    """

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not period_s > 0:
            raise ValueError(f"Deadlines: period_s {period_s} must be > 0")
        self.period_s, self.clock = period_s, clock
        self.due_s = clock()          # the deadline of the last tick handed out
        self.ticks = 0                # ticks handed out
        self.skipped = 0              # deadlines passed entirely while a tick was late

    def wait_s(self, period_s: float | None = None) -> float:
        """Seconds from now to the next tick's deadline (0.0: it is due already), one ``period_s`` (default: the
        constructor's) after the last one's; call it after each tick's work and sleep that long."""
        period = self.period_s if period_s is None else period_s
        now = self.clock()
        due = self.due_s + period
        if due < now:
            missed = math.floor((now - due) / period)     # later deadlines already past as well: skip to the latest
            self.skipped += missed
            due += missed * period
        self.due_s = due
        self.ticks += 1
        return max(0.0, due - now)


class StationServer:
    """The station, served from its own thread. See the module's docstring for the use."""

    def __init__(self, hub: StationHub, host: str = "127.0.0.1", port: int = 0, *, data_dir: Path,
                 store: ProfileStore | None = None, patient: str = "", tls: TlsConfig | None = None,
                 session_ttl_s: float = 8 * 3600.0, session_idle_s: float = 3600.0, update_hz: float = 30.0,
                 heartbeat_timeout_s: float = 10.0, send_timeout_s: float = 2.0, login_delay_s: float = 0.5,
                 max_failed_logins: int = 5, lockout_s: float = 300.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        require_tls(host, tls)
        if not 0 < update_hz <= 120:
            raise ValueError(f"station: update_hz {update_hz} must be in (0, 120]")
        self.hub, self.host, self.port = hub, host, port
        self.data_dir, self.store, self.patient, self.tls = Path(data_dir), store, patient, tls
        self.update_hz, self.send_timeout_s, self.login_delay_s = update_hz, send_timeout_s, login_delay_s
        self.clock = clock
        self.sessions = SessionManager(idle_s=session_idle_s, absolute_s=session_ttl_s, clock=clock)
        self.throttle = LoginThrottle(max_failures=max_failed_logins, lockout_s=lockout_s, clock=clock)
        self.lock = ControlLock(heartbeat_timeout_s=heartbeat_timeout_s, clock=clock)
        self.secret_created: str | None = None
        self.fingerprint: str | None = None     # of the certificate served, when TLS
        self.cert_path: Path | None = None
        self.clients: dict[str, Client] = {}
        self.dropped: deque[dict[str, Any]] = deque(maxlen=MAX_DROPPED_KEPT)   # browsers dropped as stalled
        self.counts = {"encoded": 0, "repaired": 0, "stalled": 0, "invalid": 0, "forwarded": 0, "refused": 0,
                       "busy": 0, "logins": 0, "failed_logins": 0, "locked_out": 0, "expired": 0,
                       "ticks": 0, "late_ticks_skipped": 0}
        self._pending: OrderedDict[str, tuple[str, str, str | None]] = OrderedDict()   # id -> client, type, ref
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._ssl: ssl.SSLContext | None = None
        self._checker = SecretChecker(self.data_dir)
        self._lock_seen = -1
        self._last_encoded: tuple[int, str] | None = None       # (sequence, message) of the newest encoded snapshot
        self._report: tuple[float, str] | None = None
        self._report_lock = threading.Lock()
        self._closing: set[asyncio.Task[Any]] = set()
        self._secret_stamp: tuple[int, int] | None = None

    # -- life ----------------------------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        scheme = "https" if self.tls is not None else "http"
        # Listening on every address: the machine's name is what a tablet would type (and what the certificate has).
        host = socket.gethostname() if self.host in ("0.0.0.0", "::", "") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"{scheme}://{host}:{self.port}"

    def start(self) -> None:
        """Create the secret if needed, listen, and return once the server accepts connections."""
        self.secret_created = ensure_secret(self.data_dir)
        if self.tls is not None:
            self._ssl, self.cert_path, self.fingerprint = server_context(self.tls, self.data_dir, self.host)
        self._thread = threading.Thread(target=self._run, name="station-server", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def stop(self) -> None:
        """Close every websocket and stop listening (waits for the server's thread)."""
        if self._loop is not None and self._stopping is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._stopping.set)
            self._thread.join(timeout=30)

    def stats(self) -> dict[str, Any]:
        """The server's counters and each browser's (from any thread: a snapshot of plain numbers)."""
        clients = [c.counters() for c in list(self.clients.values())]
        holder = self.lock.holder
        return {**self.counts, "clients": clients, "sessions": len(self.sessions),
                "holder": holder.name if holder else None, "hub": self.hub.stats, "dropped": list(self.dropped),
                "send_timeout_s": self.send_timeout_s, "send_buffer_bytes": SEND_BUFFER_BYTES,
                "writer_limit_bytes": WRITER_LIMIT_BYTES}

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:        # reported to start(); the game goes on without a station
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        self._stopping = asyncio.Event()
        app = self.app()
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, self.port, ssl_context=self._ssl)
            await site.start()
            self.port = int(runner.addresses[0][1])
            self._secret_stamp = self._checker.stamp()
            ticker = asyncio.create_task(self._tick_forever())
            self._ready.set()
            await self._stopping.wait()
            ticker.cancel()
            for client in list(self.clients.values()):
                await client.ws.close(code=WSCloseCode.GOING_AWAY, message=b"station stopped")
        finally:
            await runner.cleanup()

    # -- the app -------------------------------------------------------------------------------------------------
    def app(self) -> web.Application:
        app = web.Application(middlewares=[self._headers], client_max_size=64 * 1024)
        app.router.add_get("/login", self._login_page)
        app.router.add_post("/login", self._login)
        app.router.add_post("/logout", self._logout)
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/api/sessions", self._api_sessions)
        app.router.add_get("/report", self._report_page)
        app.router.add_static("/static/", STATIC, show_index=False, follow_symlinks=False)
        return app

    @web.middleware
    async def _headers(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        try:
            response = await handler(request)
        except web.HTTPException as exc:
            response = exc
        if not response.prepared:
            response.headers.setdefault("Content-Security-Policy", CSP)
            response.headers["X-Content-Type-Options"] = "nosniff"
            response.headers["X-Frame-Options"] = "DENY"
            # "same-origin", not "no-referrer": with no-referrer a browser sends "Origin: null" on its own form posts.
            response.headers["Referrer-Policy"] = "same-origin"
            response.headers["Cache-Control"] = "no-store"
        if isinstance(response, web.HTTPException):
            raise response
        return response

    def _session(self, request: web.Request, touch: bool = True) -> Session | None:
        return self.sessions.get(request.cookies.get(COOKIE), touch=touch)

    def _same_origin(self, request: web.Request) -> bool:
        """A browser's Origin must be this server (a page elsewhere must not drive the station)."""
        origin = request.headers.get("Origin")
        if origin is None:                  # not a browser's cross-site request (browsers send it there)
            return True
        return origin.split("://", 1)[-1] == request.host

    # -- login -----------------------------------------------------------------------------------------------
    def _login_html(self, message: str = "", status: int = 200) -> web.Response:
        # Nothing about the patient here: the login page is what anyone on the network can see.
        text = (STATIC / "login.html").read_text(encoding="utf-8")
        kind = "message" if status >= 400 else "message note"
        note = f'<p class="{kind}" role="alert">{html.escape(message)}</p>' if message else ""
        text = text.replace("<!--MESSAGE-->", note)
        return web.Response(text=text, content_type="text/html", status=status)

    async def _login_page(self, request: web.Request) -> web.StreamResponse:
        if self._session(request) is not None:
            raise web.HTTPFound("/")
        notes = {"expired": "Your session ended. Log in again.", "out": "You are logged out."}
        return self._login_html(notes.get(request.query.get("note", ""), ""))

    def _remote(self, request: web.Request) -> str:
        return request.remote or "?"

    async def _login(self, request: web.Request) -> web.StreamResponse:
        if not self._same_origin(request):
            return self._login_html("This login came from another site and was refused.", 403)
        remote = self._remote(request)
        wait_s = self.throttle.locked_for_s(remote)
        if wait_s > 0:
            self.counts["locked_out"] += 1
            return self._login_html(f"Too many wrong secrets from this address: try again in "
                                    f"{math.ceil(wait_s / 60)} min.", 429)
        form = await request.post()
        name = " ".join(str(form.get("name", "")).split())
        secret = str(form.get("secret", ""))
        if not 0 < len(name) <= 60:
            return self._login_html("Give your name (up to 60 characters): the patient's history records who "
                                    "made each change.", 400)
        loop = asyncio.get_running_loop()
        try:
            # scrypt costs tens of milliseconds: off the loop, so the live pages keep their updates.
            good = await loop.run_in_executor(None, self._checker.check, secret)
        except (SecretError, OSError) as exc:
            return self._login_html(str(exc), 500)
        if not good:
            self.counts["failed_logins"] += 1
            self.throttle.failed(remote)
            if self.login_delay_s > 0:
                await asyncio.sleep(self.login_delay_s)
            return self._login_html("Wrong secret. It was printed when the station first started; "
                                    "`python -m station reset-secret` makes a new one.", 401)
        self.throttle.succeeded(remote)
        self.counts["logins"] += 1
        session = self.sessions.create(name, remote)
        response = web.HTTPSeeOther("/")
        response.set_cookie(COOKIE, session.token, httponly=True, samesite="Strict", secure=self.tls is not None,
                            path="/", max_age=int(self.sessions.absolute_s))
        return response

    async def _logout(self, request: web.Request) -> web.StreamResponse:
        if not self._same_origin(request):
            raise web.HTTPForbidden(text="logout from another site refused")
        token = request.cookies.get(COOKIE)
        self.sessions.end(token)
        for client in list(self.clients.values()):
            if client.token == token:
                await self._close(client, "logged out")
        response = web.HTTPSeeOther("/login?note=out")
        response.del_cookie(COOKIE, path="/")
        return response

    # -- pages and API -------------------------------------------------------------------------------------------
    async def _index(self, request: web.Request) -> web.StreamResponse:
        if self._session(request) is None:
            raise web.HTTPFound("/login")
        return web.FileResponse(STATIC / "index.html", headers={"Content-Type": "text/html; charset=utf-8"})

    def _sessions_dir(self) -> Path | None:
        if self.store is None or not self.patient:
            return None
        return Path(self.store.folder(self.patient)) / "sessions"

    async def _api_sessions(self, request: web.Request) -> web.StreamResponse:
        if self._session(request) is None:
            raise web.HTTPUnauthorized(text="log in first")
        folder = self._sessions_dir()
        if folder is None:
            return web.json_response({"patient": self.patient, "sessions": [], "note": "no patient profiles here"})
        rows = await asyncio.get_running_loop().run_in_executor(None, _session_rows, folder)
        return web.json_response({"patient": self.patient, "sessions": rows}, dumps=_dumps)

    async def _report_page(self, request: web.Request) -> web.StreamResponse:
        if self._session(request) is None:
            raise web.HTTPFound("/login")
        if self.store is None or not self.patient:
            raise web.HTTPNotFound(text="This station has no patient profile to report on.")
        try:
            text = await asyncio.get_running_loop().run_in_executor(None, self._render_report)
        except Exception as exc:            # the report's own errors name the file; show them, keep serving
            raise web.HTTPNotFound(text=f"No report: {exc}") from exc
        return web.Response(text=text, content_type="text/html", headers={"Content-Security-Policy": REPORT_CSP})

    def _render_report(self) -> str:
        # matplotlib is loaded only when a report is asked for (and profiles.report is not type-checked strictly).
        build_report = importlib.import_module("profiles.report").build_report
        with self._report_lock:
            now = time.monotonic()
            if self._report is not None and now - self._report[0] < REPORT_CACHE_S:
                return self._report[1]
            assert self.store is not None
            profile = self.store.load(self.patient)
            folder = self._sessions_dir()
            assert folder is not None
            with tempfile.TemporaryDirectory(prefix="magupta-station-report-") as tmp:
                out = build_report(profile, folder, Path(tmp) / "report.html")
                text = out.read_text(encoding="utf-8")
            self._report = (now, text)
            return text

    # -- the websocket -------------------------------------------------------------------------------------------
    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        session = self._session(request)
        if session is None:
            raise web.HTTPUnauthorized(text="log in first")
        if not self._same_origin(request):
            raise web.HTTPForbidden(text="a websocket from another site is refused")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=64 * 1024, writer_limit=WRITER_LIMIT_BYTES)
        await ws.prepare(request)
        _limit_send_buffer(request.transport)
        client = Client(uuid.uuid4().hex, ws, session, request.cookies.get(COOKIE, ""), request.transport,
                        opened_s=self.clock())
        self.clients[client.id] = client
        writer = asyncio.create_task(self._write(client))
        client.tell({"type": "hello", "client": client.id, "name": session.name, "patient": self.patient,
                     "heartbeat_s": HEARTBEAT_S, "update_hz": self.update_hz})
        client.tell(self._lock_message(client))
        sequence, snapshot = self.hub.latest()
        encoded = self._encoded(sequence, snapshot)
        if encoded is not None:
            client.offer(sequence, encoded)
        try:
            async for message in ws:
                if message.type == WSMsgType.TEXT:
                    self._receive(client, message.data)
                elif message.type == WSMsgType.BINARY:
                    self._invalid(client, "binary messages are not understood; send JSON text", None)
        finally:
            self.clients.pop(client.id, None)
            writer.cancel()
            if self.lock.disconnected(client.id):
                self._tell_lock()
        return ws

    async def _write(self, client: Client) -> None:
        """Send ``client`` its control messages, then the newest snapshot; a send that stalls drops the client."""
        ws = client.ws
        try:
            while not ws.closed:
                await client.wake.wait()
                client.wake.clear()
                while client.control and not ws.closed:
                    await asyncio.wait_for(ws.send_str(client.control.popleft()), self.send_timeout_s)
                message, client.slot = client.slot, None
                if message is not None and not ws.closed:
                    await asyncio.wait_for(ws.send_str(message), self.send_timeout_s)
                    client.sent += 1
        except (asyncio.TimeoutError, TimeoutError):
            self.counts["stalled"] += 1
            client.closed_reason = "stalled"
            self.clients.pop(client.id, None)
            self.dropped.append({**client.counters(), "reason": "stalled",
                                 "connected_s": round(self.clock() - client.opened_s, 2)})
            if self.lock.disconnected(client.id):
                self._tell_lock()
            # It would not read a closing handshake either: abort the connection.
            if client.transport is not None:
                client.transport.abort()
        except (ConnectionError, RuntimeError):
            pass                            # the browser went away; the reader's loop ends and cleans up

    async def _close(self, client: Client, reason: str) -> None:
        client.closed_reason = reason
        self.clients.pop(client.id, None)
        # Not awaited here: a browser that does not answer the closing handshake must not hold up the tick.
        task = asyncio.create_task(client.ws.close(code=CLOSE_EXPIRED, message=reason.encode("utf-8")[:100]))
        self._closing.add(task)
        task.add_done_callback(self._closing.discard)

    def _receive(self, client: Client, text: str) -> None:
        try:
            command, ref = parse(text)
        except CommandError as exc:
            self._invalid(client, str(exc), None)
            return
        self.sessions.get(client.token)        # any message is activity: the session stays alive
        kind = command["type"]
        if kind == "heartbeat":
            self.lock.heartbeat(client.id)
        elif kind == "take_control":
            ok, sentence = self.lock.take(client.id, client.session.name)
            client.tell({"type": "control", "ok": ok, "message": sentence, "ref": ref})
            self._tell_lock()
        elif kind == "release_control":
            released = self.lock.release(client.id)
            client.tell({"type": "control", "ok": released, "ref": ref,
                         "message": "You released control." if released else "You did not have control."})
            self._tell_lock()
        elif kind in CONTROL:
            refusal = self.lock.refusal(client.id)
            if refusal is not None:
                self.counts["refused"] += 1
                client.tell({"type": "reply", "ok": False, "message": refusal, "command": kind, "ref": ref})
                return
            self.lock.heartbeat(client.id)
            command["id"], command["by"] = uuid.uuid4().hex, client.session.name
            if not self.hub.submit(command):
                self.counts["busy"] += 1
                client.tell({"type": "reply", "ok": False, "command": kind, "ref": ref,
                             "message": "The game has too many commands waiting; try again in a moment."})
                return
            client.commands += 1
            self.counts["forwarded"] += 1
            self._pending[command["id"]] = (client.id, kind, ref)
            while len(self._pending) > MAX_PENDING_COMMANDS:
                self._pending.popitem(last=False)
            client.tell({"type": "accepted", "id": command["id"], "command": kind, "ref": ref})

    def _invalid(self, client: Client, message: str, ref: str | None) -> None:
        client.errors += 1
        self.counts["invalid"] += 1
        client.tell({"type": "error", "message": message, "ref": ref})

    def _lock_message(self, client: Client) -> dict[str, Any]:
        holder = self.lock.holder
        return {"type": "lock", "holder": holder.name if holder else None,
                "mine": holder is not None and holder.client == client.id}

    def _tell_lock(self) -> None:
        if self.lock.changes != self._lock_seen:
            self._lock_seen = self.lock.changes
            for client in list(self.clients.values()):
                client.tell(self._lock_message(client))

    # -- the tick ------------------------------------------------------------------------------------------------
    async def _tick_forever(self, clock: Callable[[], float] = time.monotonic,
                            sleep: Callable[[float], Awaitable[Any]] = asyncio.sleep) -> None:
        """Forward replies, expire the lock and sessions, and offer each new snapshot to every browser, on the fixed
        deadlines of `Deadlines` (``update_hz`` with browsers, 4 Hz without). ``clock`` and ``sleep`` are the
        monotonic clock and asyncio's sleep; a test hands in its own pair to count ticks against its own clock."""
        period_s = 1.0 / self.update_hz
        ticks = Deadlines(period_s, clock)
        last_sequence = -1
        last_check = 0.0
        while True:
            await sleep(ticks.wait_s(period_s if self.clients else max(period_s, 0.25)))
            self.counts["ticks"] = ticks.ticks
            self.counts["late_ticks_skipped"] = ticks.skipped
            for reply in self.hub.replies():
                self._route(reply)
            self.lock.expire()
            self._tell_lock()
            now = clock()
            if now - last_check >= 1.0:
                last_check = now
                await self._expire_sessions()
            if not self.clients:
                continue
            sequence, snapshot = self.hub.latest()
            if snapshot is None or sequence == last_sequence:
                continue
            last_sequence = sequence
            message = self._encoded(sequence, snapshot)
            if message is None:
                continue
            for client in list(self.clients.values()):
                client.offer(sequence, message)

    def _encoded(self, sequence: int, snapshot: dict[str, Any] | None) -> str | None:
        """The message for the hub's snapshot ``sequence``, encoded once (the tick and a browser that just connected
        share it); None without a snapshot or when it cannot be encoded (counted with the repaired ones)."""
        if snapshot is None:
            return None
        if self._last_encoded is not None and self._last_encoded[0] == sequence:
            return self._last_encoded[1]
        try:
            message, repaired = encode_snapshot(sequence, snapshot)
        except (TypeError, ValueError):
            self.counts["repaired"] += 1
            return None
        self.counts["encoded"] += 1
        self.counts["repaired"] += repaired
        self._last_encoded = (sequence, message)
        return message

    def _route(self, reply: dict[str, Any]) -> None:
        pending = self._pending.pop(reply.get("id", ""), None)
        if pending is None:
            return
        client_id, kind, ref = pending
        client = self.clients.get(client_id)
        if client is not None:
            client.tell({"type": "reply", "id": reply["id"], "ok": reply["ok"], "message": reply["message"],
                         "command": kind, "ref": ref})

    async def _expire_sessions(self) -> None:
        stamp = self._checker.stamp()
        if stamp != self._secret_stamp:
            # The secret was reset (`python -m station reset-secret`): whoever had the old one is logged out.
            if self._secret_stamp is not None:
                self.sessions.clear()
            self._secret_stamp = stamp
        for client in list(self.clients.values()):
            if self.sessions.get(client.token, touch=False) is None:
                self.counts["expired"] += 1
                await self._close(client, "session expired")


def _limit_send_buffer(transport: asyncio.BaseTransport | None) -> None:
    """Bound what a websocket's connection holds unsent (see `SEND_BUFFER_BYTES`): the kernel's send buffer of its
    socket (under TLS too: the transport hands out the TCP socket) and asyncio's write buffer."""
    if transport is None:
        return
    sock = transport.get_extra_info("socket")
    try:
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        if isinstance(transport, asyncio.WriteTransport):
            transport.set_write_buffer_limits(high=WRITER_LIMIT_BYTES)
    except (OSError, NotImplementedError):
        pass                # a platform that refuses keeps its default: only a stall shows later


def _session_rows(folder: Path) -> list[dict[str, Any]]:
    from profiles.history import session_rows

    return [{"folder": row.folder.name, "started": row.started.isoformat() if row.started else None,
             "week": row.week, "closed": row.closed, "plays": row.plays, "games": row.games}
            for row in session_rows(folder)]


def _dumps(value: Any) -> str:
    return json.dumps(_finite(value), default=_plain)
