"""A twin of the bHaptics Player (legacy v2 websocket, DEVICES.md 5): a websockets server on 127.0.0.1 that
records every message it receives, keeps the frames playing per key, answers with ``ActiveKeys`` and
``ConnectedPositions`` after each message and every ``status_period_s``, and counts submissions for one position
closer than 100 ms (the rate the real Player's clients must keep).

>>> import json
>>> from websockets.sync.client import connect
>>> with PlayerTwin() as player:
...     with connect(player.url, proxy=None, compression=None) as ws:
...         ws.send(json.dumps({"Submit": [{"Type": "frame", "Key": "k", "Frame": {"position": "VestFront",
...                  "dotPoints": [{"index": 2, "intensity": 50}], "durationMillis": 1000}}]}))
...         status = json.loads(ws.recv(timeout=5))
...     levels = player.levels("VestFront")
>>> status["ActiveKeys"], levels[:4]
(['k'], [0.0, 0.0, 0.5, 0.0])
"""
from __future__ import annotations

import asyncio
import json
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

PATH = "/v2/feedbacks"
MIN_SUBMIT_S = 0.1


class PlayerTwin:
    def __init__(self, positions: Sequence[str] = ("VestFront", "VestBack"), status_period_s: float = 0.5,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.positions = list(positions)
        self.status_period_s, self.clock = status_period_s, clock
        self.received: deque[tuple[float, dict[str, Any]]] = deque(maxlen=100_000)
        self.frames: dict[str, tuple[float, dict[str, Any]]] = {}       # key -> (received at, frame)
        self.last_submit_s: dict[str, float] = {}
        self.too_fast = 0
        self.bad_messages = 0
        self.connections = 0
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._server: Server | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="twin-bhaptics-player", daemon=True)
        self._thread.start()
        if not self._ready.wait(5.0) or self._server is None:
            raise RuntimeError("the bHaptics Player twin did not start")
        self.port: int = self._server.sockets[0].getsockname()[1]
        self.url = f"ws://127.0.0.1:{self.port}{PATH}"

    def __enter__(self) -> PlayerTwin:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)

        async def start() -> None:
            self._server = await serve(self._handle, "127.0.0.1", 0, compression=None, ping_interval=None)
            self._ready.set()

        self._loop.run_until_complete(start())
        self._loop.run_forever()

    def status(self) -> dict[str, Any]:
        return {"ActiveKeys": self.active_keys(), "ConnectedPositions": list(self.positions)}

    async def _handle(self, conn: ServerConnection) -> None:
        if conn.request is None or not conn.request.path.startswith(PATH):
            await conn.close(1008, "only /v2/feedbacks")
            return
        self.connections += 1
        try:
            while True:
                try:
                    message = await asyncio.wait_for(conn.recv(), timeout=self.status_period_s)
                except asyncio.TimeoutError:
                    await conn.send(json.dumps(self.status()))
                    continue
                self._record(message)
                await conn.send(json.dumps(self.status()))
        except ConnectionClosed:
            return

    def _record(self, message: str | bytes) -> None:
        now = self.clock()
        try:
            doc = json.loads(message)
            submits = doc.get("Submit", [])
        except (ValueError, AttributeError):
            self.bad_messages += 1
            return
        with self._lock:
            self.received.append((now, doc))
            for item in submits:
                if item.get("Type") != "frame" or "Frame" not in item:
                    continue
                frame = item["Frame"]
                position = frame.get("position", "")
                if now - self.last_submit_s.get(position, -1.0) < MIN_SUBMIT_S - 1e-3:
                    self.too_fast += 1
                self.last_submit_s[position] = now
                self.frames[str(item.get("Key", ""))] = (now, frame)

    def active_keys(self, now_s: float | None = None) -> list[str]:
        now = self.clock() if now_s is None else now_s
        with self._lock:
            return sorted(k for k, (t, f) in self.frames.items()
                          if now < t + f.get("durationMillis", 0) / 1000.0 and
                          any(d.get("intensity", 0) > 0 for d in f.get("dotPoints", [])))

    def levels(self, position: str, now_s: float | None = None, dots: int = 20) -> list[float]:
        """Each dot's intensity (0..1) at ``now_s`` from the frames still playing at ``position``."""
        now = self.clock() if now_s is None else now_s
        out = [0.0] * dots
        with self._lock:
            for t, frame in self.frames.values():
                if frame.get("position") != position or now >= t + frame.get("durationMillis", 0) / 1000.0:
                    continue
                for dot in frame.get("dotPoints", []):
                    index = int(dot.get("index", -1))
                    if 0 <= index < dots:
                        out[index] = max(out[index], float(dot.get("intensity", 0)) / 100.0)
        return out

    def close(self) -> None:
        async def stop() -> None:
            if self._server is not None:
                self._server.close()
                await self._server.wait_closed()

        if self._loop.is_running():
            asyncio.run_coroutine_threadsafe(stop(), self._loop).result(timeout=5)
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()
