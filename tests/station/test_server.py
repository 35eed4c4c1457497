"""StationServer on loopback with an aiohttp client: no data without a session, login, the websocket's updates and
commands, the lock, expiry, and a browser that stops reading costs a bounded slot, not a growing queue; the tick's
rate on the server's own (injected) clock."""
from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import aiohttp
import numpy
import pytest
from aiohttp import web

from profiles.store import ProfileStore
from station.hub import StationHub
from station.server import CLOSE_EXPIRED, Client, Deadlines, StationServer
from tests.station.conftest import Station, wait_for


def run(coroutine: Any) -> Any:
    return asyncio.run(coroutine)


async def login(http: aiohttp.ClientSession, station: Station, name: str = "Dr Lee",
                secret: str | None = None) -> aiohttp.ClientResponse:
    return await http.post(station.url + "/login", data={"name": name, "secret": secret or station.secret},
                           allow_redirects=False)


def session() -> aiohttp.ClientSession:
    # unsafe=True: the cookie jar keeps cookies of an IP address (127.0.0.1).
    return aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))


async def receive_until(ws: aiohttp.ClientWebSocketResponse, kind: str, timeout_s: float = 30.0,
                        **match: Any) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = await ws.receive(timeout=timeout_s)
        assert message.type == aiohttp.WSMsgType.TEXT, message
        data = json.loads(message.data)
        if data["type"] == kind and all(data.get(k) == v for k, v in match.items()):
            return data
    raise AssertionError(f"no {kind} message {match}")


def test_nothing_without_a_session(station: Station) -> None:
    async def check() -> None:
        async with session() as http:
            for path in ("/", "/report"):
                response = await http.get(station.url + path, allow_redirects=False)
                assert response.status == 302 and response.headers["Location"] == "/login", path
            response = await http.get(station.url + "/api/sessions")
            assert response.status == 401
            assert "P-0042" not in await response.text()
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await http.ws_connect(station.url + "/ws")
            assert refused.value.status == 401
            # A made-up cookie is no session either.
            http.cookie_jar.update_cookies({"magupta_station": "forged"})
            assert (await http.get(station.url + "/api/sessions")).status == 401
            page = await http.get(station.url + "/login")
            assert page.status == 200 and "default-src 'self'" in page.headers["Content-Security-Policy"]
            assert "<script>" not in await page.text()
    run(check())


def test_login_cookie_and_logout(station: Station) -> None:
    async def check() -> None:
        async with session() as http:
            response = await login(http, station)
            assert response.status == 303 and response.headers["Location"] == "/"
            cookie = response.headers["Set-Cookie"]
            assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Secure" not in cookie
            sessions = await (await http.get(station.url + "/api/sessions")).json()
            assert sessions["patient"] == "P-0042" and sessions["sessions"] == []
            assert (await http.get(station.url + "/", allow_redirects=False)).status == 200
            await http.post(station.url + "/logout", allow_redirects=False)
            assert (await http.get(station.url + "/api/sessions")).status == 401
    run(check())


def test_wrong_secret_is_refused_and_guessing_is_locked_out(station: Station) -> None:
    async def check() -> None:
        async with session() as http:
            for _ in range(5):
                response = await login(http, station, secret="wrong-guess")
                assert response.status == 401 and "Wrong secret" in await response.text()
            response = await login(http, station)        # even the right secret, while locked out
            assert response.status == 429 and "try again" in await response.text()
            station.clock.advance(301)
            assert (await login(http, station)).status == 303
            response = await login(http, station, name="   ")
            assert response.status == 400
    run(check())
    assert station.server.counts["failed_logins"] == 5 and station.server.counts["locked_out"] == 1


def test_expired_session_is_refused_and_its_websocket_closed(station: Station) -> None:
    async def check() -> None:
        async with session() as http:
            await login(http, station)
            ws = await http.ws_connect(station.url + "/ws")
            await receive_until(ws, "snapshot")
            station.clock.advance(8 * 3600 + 1)           # past the absolute lifetime
            deadline = time.monotonic() + 60              # a stall guard: snapshots arrive until the close
            while True:                                   # the server closes it on its next tick or so
                message = await ws.receive(timeout=60)
                if message.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
                assert time.monotonic() < deadline, "the expired session's websocket was never closed"
            assert ws.close_code == CLOSE_EXPIRED
            assert (await http.get(station.url + "/api/sessions")).status == 401
            with pytest.raises(aiohttp.WSServerHandshakeError):
                await http.ws_connect(station.url + "/ws")
    run(check())


def test_websocket_updates_commands_and_the_lock(station: Station) -> None:
    async def check() -> None:
        async with session() as lee, session() as sam:
            await login(lee, station, "Dr Lee")
            await login(sam, station, "Sam")
            ws_lee = await lee.ws_connect(station.url + "/ws")
            ws_sam = await sam.ws_connect(station.url + "/ws")
            hello = await receive_until(ws_lee, "hello")
            assert hello["name"] == "Dr Lee" and hello["patient"] == "P-0042"
            first = await receive_until(ws_lee, "snapshot")
            second = await receive_until(ws_lee, "snapshot")
            assert second["seq"] > first["seq"]
            assert second["snapshot"]["patient"] == {"id": "P-0042", "alias": "Sailor"}

            # Without the lock a command is refused with a sentence and never reaches the game.
            await ws_sam.send_json({"type": "pause", "ref": "s1"})
            refused = await receive_until(ws_sam, "reply", ref="s1")
            assert not refused["ok"] and "take control first" in refused["message"]

            await ws_lee.send_json({"type": "take_control", "ref": "l1"})
            assert (await receive_until(ws_lee, "control", ref="l1"))["ok"]
            assert (await receive_until(ws_sam, "lock", holder="Dr Lee"))["mine"] is False
            await ws_sam.send_json({"type": "take_control", "ref": "s2"})
            taken = await receive_until(ws_sam, "control", ref="s2")
            assert not taken["ok"] and "Dr Lee has control" in taken["message"]
            await ws_sam.send_json({"type": "pause", "ref": "s3"})
            assert "Dr Lee has control" in (await receive_until(ws_sam, "reply", ref="s3"))["message"]

            await ws_lee.send_json({"type": "pause", "ref": "l2"})
            assert (await receive_until(ws_lee, "accepted", ref="l2"))["command"] == "pause"
            reply = await receive_until(ws_lee, "reply", ref="l2")
            assert reply["ok"] and reply["message"] == "Paused."
            paused = await receive_until(ws_sam, "snapshot")
            while not paused["snapshot"]["minigame"]["paused"]:
                paused = await receive_until(ws_sam, "snapshot")

            # The game's refusal comes back to the sender; the shape check happens before the game.
            await ws_lee.send_json({"type": "set_parameters", "game": "lantern_lift", "values": {"reaches": 99},
                                    "ref": "l3"})
            reply = await receive_until(ws_lee, "reply", ref="l3")
            assert not reply["ok"] and "outside 3 to 40" in reply["message"]
            await ws_lee.send_json({"type": "set_parameters", "game": "lantern_lift", "values": {"reaches": 12},
                                    "ref": "l4"})
            assert (await receive_until(ws_lee, "reply", ref="l4"))["ok"]
            for bad in ('{"type": "launch"}', '{"type": "set_haptic_strength", "mode": "cue", "value": "x"}',
                        "not json", '{"type": "pause", "extra": 1}'):
                await ws_lee.send_str(bad)
                assert (await receive_until(ws_lee, "error"))["message"]

            await ws_lee.close()                          # the lock dies with its connection
            assert (await receive_until(ws_sam, "lock", holder=None))["mine"] is False
            await ws_sam.send_json({"type": "take_control", "ref": "s4"})
            assert (await receive_until(ws_sam, "control", ref="s4"))["ok"]
            await ws_sam.close()
    run(check())
    stats = station.server.stats()
    assert stats["invalid"] == 4 and stats["refused"] == 2 and stats["forwarded"] == 3
    assert station.logged == [{"what": "lantern_lift.reaches", "old": 10, "new": 12,
                               "why": "from the station by Dr Lee"}]
    history = station.store.load("P-0042").history
    assert history[-1]["why"] == "from the station by Dr Lee" and history[-1]["new"] == 12


def test_lock_expires_without_heartbeats(station: Station) -> None:
    async def check() -> None:
        async with session() as lee, session() as sam:
            await login(lee, station, "Dr Lee")
            await login(sam, station, "Sam")
            ws_lee = await lee.ws_connect(station.url + "/ws")
            ws_sam = await sam.ws_connect(station.url + "/ws")
            await ws_lee.send_json({"type": "take_control", "ref": "l1"})
            assert (await receive_until(ws_lee, "control", ref="l1"))["ok"]
            # Sam hears of the holder first (this also reads past the "nobody" lock message sent on connecting,
            # which would otherwise satisfy the wait below before anything expired).
            assert (await receive_until(ws_sam, "lock", holder="Dr Lee"))["mine"] is False
            assert station.server.lock.holder is not None
            station.clock.advance(11)                     # Dr Lee's page went silent (no heartbeat)
            assert (await receive_until(ws_sam, "lock", holder=None))["holder"] is None
            await ws_lee.close()
            await ws_sam.close()
    run(check())


def test_sessions_and_report_are_served(tmp_path: Path) -> None:
    from profiles.cohort import CohortSpec, write_cohort

    write_cohort(tmp_path, CohortSpec(patients=1, weeks=2, cut_off=False))
    hub = StationHub()
    server = StationServer(hub, data_dir=tmp_path, store=ProfileStore(tmp_path), patient="C-01", login_delay_s=0)
    server.start()
    try:
        async def check() -> None:
            async with session() as http:
                await http.post(server.url + "/login", data={"name": "Lee", "secret": server.secret_created})
                rows = (await (await http.get(server.url + "/api/sessions")).json())["sessions"]
                assert len(rows) >= 2 and all(r["closed"] for r in rows)
                report = await http.get(server.url + "/report")
                text = await report.text()
                assert report.status == 200 and "Progress report" in text and "data:image/png;base64," in text
                assert "script-src" not in report.headers["Content-Security-Policy"]
        run(check())
    finally:
        server.stop()


# -- a browser that stops reading ---------------------------------------------------------------------------------
class BigFeed:
    """A game publishing large snapshots (so a client that does not read fills its socket quickly)."""

    def __init__(self, hub: StationHub, size: int = 200_000) -> None:
        self.hub, self.padding, self.stop = hub, "x" * size, threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        i = 0
        while not self.stop.wait(1 / 60):
            i += 1
            self.hub.publish({"time_s": i / 60, "padding": self.padding})


@pytest.fixture
def big_station(tmp_path: Path) -> Iterator[tuple[StationServer, str]]:
    hub = StationHub()
    feed = BigFeed(hub)
    # The send timeout is what tells a frozen tab from a slow reader: generous, so the reading client (this test's
    # own event loop, sharing a busy machine) is never taken for a stalled one.
    server = StationServer(hub, data_dir=tmp_path, update_hz=60, send_timeout_s=5.0, login_delay_s=0)
    server.start()
    feed.thread.start()
    try:
        yield server, str(server.secret_created)
    finally:
        feed.stop.set()
        server.stop()


def silent_websocket(port: int, cookie: str) -> socket.socket:
    """A websocket client that completes the handshake and then never reads (a frozen tab)."""
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nCookie: magupta_station={cookie}\r\n"
                  "\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def test_a_client_that_stops_reading_is_bounded_then_dropped(big_station: tuple[StationServer, str]) -> None:
    server, secret = big_station

    async def check() -> None:
        async with session() as http:
            response = await http.post(server.url + "/login", data={"name": "Lee", "secret": secret},
                                       allow_redirects=False)
            cookie = response.cookies["magupta_station"].value
            frozen = await asyncio.get_running_loop().run_in_executor(None, silent_websocket, server.port, cookie)
            frozen_id = await asyncio.get_running_loop().run_in_executor(
                None, lambda: wait_for(lambda: next(iter(server.clients), None), what="the frozen tab"))
            reader = await http.ws_connect(server.url + "/ws", max_msg_size=0)
            deadline = time.monotonic() + 60
            received, skipped = 0, 0
            # While the frozen tab stalls, the reading one keeps getting snapshots, and what waits for the frozen
            # one is one snapshot at most (its slot) plus a bounded control queue; the rest are skipped, counted.
            while time.monotonic() < deadline:
                message = await reader.receive(timeout=30)
                received += json.loads(message.data)["type"] == "snapshot"
                for client in server.stats()["clients"]:
                    assert client["queued_control"] <= 64
                    if client["id"] == frozen_id:
                        skipped = client["skipped"]
                if server.counts["stalled"] >= 1 and received > 30:
                    break
            frozen.close()
            # Its final counters (kept by the server when it dropped it, however early that came).
            gone = [d for d in server.stats()["dropped"] if d["id"] == frozen_id]
            assert len(gone) == 1 and gone[0]["reason"] == "stalled", server.stats()
            skipped = max(skipped, gone[0]["skipped"])
            assert skipped > 0 and gone[0]["queued_control"] <= 64
            assert server.counts["stalled"] == 1, server.stats()
            assert frozen_id is not None and frozen_id not in server.clients
            assert len(server.clients) == 1
            reading = server.stats()["clients"][0]
            assert reading["sent"] > 30
            await reader.close()
    run(check())


def test_resetting_the_secret_logs_everyone_out(station: Station) -> None:
    from station.auth import reset

    async def check() -> None:
        async with session() as http:
            await login(http, station)
            assert (await http.get(station.url + "/api/sessions")).status == 200
            new = reset(station.data_dir)
            await asyncio.get_running_loop().run_in_executor(None, lambda: wait_for(
                lambda: len(station.server.sessions) == 0, what="the sessions to end"))
            assert (await http.get(station.url + "/api/sessions")).status == 401
            assert (await login(http, station)).status == 401          # the old secret
            assert (await login(http, station, secret=new)).status == 303
    run(check())


def test_a_snapshot_with_nan_is_sent_with_nulls(tmp_path: Path) -> None:
    hub = StationHub()
    server = StationServer(hub, data_dir=tmp_path, login_delay_s=0)
    server.start()
    try:
        async def check() -> None:
            async with session() as http:
                await http.post(server.url + "/login", data={"name": "Lee", "secret": server.secret_created})
                ws = await http.ws_connect(server.url + "/ws")
                hub.publish({"time_s": 1.0, "signals": {"a": {"value": float("nan")}}, "n": numpy.int64(3)})
                snapshot = (await receive_until(ws, "snapshot"))["snapshot"]
                assert snapshot == {"time_s": 1.0, "signals": {"a": {"value": None}}, "n": 3}
                await ws.close()
        run(check())
        assert server.counts["repaired"] == 1
    finally:
        server.stop()


# --- the tick's rate, on a clock of the test's own (nothing here depends on the machine's speed) --------------------
class SteppedTime:
    """The server's clock and the tick's sleep: sleeping moves the clock to the deadline, and each tick's work then
    costs ``work_s`` of it. A fake game publishes at ``feed_hz`` meanwhile, half a period out of phase with the tick;
    the fake writer takes the browser's slot before each sleep (as the real one does between ticks)."""

    class Finished(Exception):
        pass

    def __init__(self, hub: StationHub, feed_hz: float, work_s: float, run_s: float) -> None:
        self.hub, self.feed_period_s, self.work_s = hub, 1.0 / feed_hz, work_s
        self.now_s = 1000.0
        self.end_s = self.now_s + run_s
        self.next_feed_s = self.now_s + self.feed_period_s / 2
        self.published = 0
        self.client: Client | None = None
        self.delivered = 0
        self.wake_times_s: list[float] = []

    def clock(self) -> float:
        return self.now_s

    async def sleep(self, delay_s: float) -> None:
        if self.client is not None and self.client.slot is not None:
            self.client.slot = None
            self.delivered += 1
        assert delay_s >= 0
        wake_s = self.now_s + delay_s
        if wake_s > self.end_s:
            raise self.Finished
        while self.next_feed_s <= wake_s:
            self.published += 1
            self.hub.publish({"time_s": self.next_feed_s, "n": self.published})
            self.next_feed_s += self.feed_period_s
        self.wake_times_s.append(wake_s)
        self.now_s = wake_s + self.work_s


def test_deadlines_keep_the_rate_whatever_the_work_and_skip_missed_ticks_without_a_burst() -> None:
    now = [0.0]
    ticks = Deadlines(1 / 30, clock=lambda: now[0])
    wakes = []
    for i in range(300):                            # ten seconds of ticks, each tick's work 0 to 9 ms
        now[0] += ticks.wait_s()
        wakes.append(now[0])
        now[0] += (i % 10) / 1000
    assert wakes[-1] == pytest.approx(10.0, abs=1e-9) and ticks.skipped == 0
    # A stall of 100 ms: the late tick runs at once, the two deadlines inside the stall are skipped (not made up
    # as a burst of ticks), and the next tick is back on the grid.
    now[0] += 0.1
    assert ticks.wait_s() == 0.0 and ticks.skipped == 2
    grid = round(now[0] * 30 + 0.5) / 30               # the first deadline after the stall
    assert now[0] + ticks.wait_s() == pytest.approx(grid, abs=1e-9)


def test_a_30_hz_feed_reaches_a_reading_browser_30_times_per_second_of_the_servers_clock(tmp_path: Path) -> None:
    hub = StationHub()
    # The tick's work costs 4 ms of the server's clock: sleeping a period after it ran at 26.8 Hz.
    time_ = SteppedTime(hub, feed_hz=30.0, work_s=0.004, run_s=10.0)
    server = StationServer(hub, data_dir=tmp_path, update_hz=30.0, clock=time_.clock)
    session = server.sessions.create("Lee", "127.0.0.1")
    client = Client("reader", web.WebSocketResponse(), session, session.token)
    server.clients[client.id] = client
    time_.client = client
    with pytest.raises(SteppedTime.Finished):
        asyncio.run(server._tick_forever(clock=time_.clock, sleep=time_.sleep))
    per_s = time_.delivered / 10.0
    assert 29.5 <= per_s <= 30.0, (per_s, time_.published, server.counts)
    assert client.skipped == 0 and server.counts["late_ticks_skipped"] == 0
    assert server.counts["encoded"] == time_.delivered + (client.slot is not None)
    # Each tick woke on its deadline: a whole number of periods after the first.
    steps = numpy.diff(time_.wake_times_s) * 30.0
    assert numpy.allclose(steps, 1.0, atol=1e-6), steps
