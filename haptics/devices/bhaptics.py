"""bHaptics vests and sleeves through the bHaptics Player's local websocket (legacy v2, DEVICES.md 5).

The Player runs on this machine and listens on ``ws://127.0.0.1:15881/v2/feedbacks``; this driver connects there
and nowhere else unless the rig sets ``allow_remote: true``. Our tactors are the Player's dots, position by
position (``positions``, VestFront and VestBack by default: tactors 0-19 and 20-39). A change is sent as a direct
frame per position::

    {"Submit": [{"Type": "frame", "Key": "magupta-<device>-<position>",
                 "Frame": {"position": "VestFront", "dotPoints": [{"index": i, "intensity": 0-100}],
                           "durationMillis": 200}}]}

At most one submission per position every 100 ms (the Player's clients broke when faster): a change that comes
sooner waits for its turn, and a position with dots on is refreshed every 100 ms with frames that play 200 ms, so
when the game dies its dots stop within 200 ms by themselves. A frame with the same key replaces the last one; an
all-zero frame turns the position off. The time resolution on bHaptics is therefore 100 ms per position:
saltation pulses shorter than that belong on the vibrotactor board. The Player's replies (``ActiveKeys``,
``ConnectedPositions``) are read and kept.

>>> from haptics.devices.bhaptics_twin import PlayerTwin
>>> with PlayerTwin() as player:
...     vest = BHapticsPlayer("vest", 40, config={"url": player.url})
...     vest.open(); vest.send({t: (0.5 if t == 21 else 0.0) for t in range(40)})
...     import time; deadline = time.monotonic() + 5
...     while player.levels("VestBack")[1] != 0.5 and time.monotonic() < deadline:
...         time.sleep(0.002)
...     on = player.levels("VestBack")[:3]
...     vest.close()
>>> on
[0.0, 0.5, 0.0]
"""
from __future__ import annotations

import json
import socket
import time
from collections.abc import Callable, Mapping
from typing import Any
from urllib.parse import urlencode, urlparse

from haptics.devices.base import DeviceError, HapticDevice, Param
from haptics.safety import SafetyLimits

PLAYER_URL = "ws://127.0.0.1:15881/v2/feedbacks"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
# Dots per position: 20 a vest side (DEVICES.md); the arm sleeves (Tactosy), the head (Tactal) and the gloves have
# 6, the hand and foot units 3 (bHaptics' product sheets; DEVICES.md names 0-5 for the gloves).
POSITIONS = {"VestFront": 20, "VestBack": 20, "ForearmL": 6, "ForearmR": 6, "Head": 6, "HandL": 3, "HandR": 3,
             "FootL": 3, "FootR": 3, "GloveL": 6, "GloveR": 6}
MIN_SUBMIT_S = 0.1           # per position
HOLD_MS = 200                # each frame plays this long; refreshed every MIN_SUBMIT_S while dots are on


class BHapticsPlayer(HapticDevice):
    type_name = "bhaptics"
    description = "bHaptics vests and sleeves through the bHaptics Player on this machine (websocket, loopback)"
    default_tactors = 40
    max_tactors = 200
    params = {
        "url": Param(str, PLAYER_URL, "the Player's websocket (loopback only unless allow_remote)"),
        "allow_remote": Param(bool, False, "allow a Player on another machine (off: 127.0.0.1 only)"),
        "positions": Param(list, ["VestFront", "VestBack"], "the Player's positions, in tactor order"),
        "app_id": Param(str, "", "optional ?app_id= for the Player"),
        "app_name": Param(str, "Magupta", "optional ?app_name= for the Player"),
    }

    def __init__(self, name: str = "", tactor_count: int = 0, limits: SafetyLimits | None = None,
                 config: Mapping[str, Any] | None = None, twin: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, tactor_count, limits, config, twin)
        positions = list(self.config["positions"])
        unknown = [p for p in positions if p not in POSITIONS]
        if unknown or not positions:
            raise ValueError(f"positions {positions} must name bHaptics positions: {', '.join(POSITIONS)}")
        self.dots: list[tuple[str, int]] = [(p, i) for p in positions for i in range(POSITIONS[p])]
        if tactor_count and tactor_count != len(self.dots) and tactor_count != self.default_tactors:
            raise ValueError(f"tactors {tactor_count} but positions {positions} have {len(self.dots)} dots; "
                             f"leave tactors out or set it to {len(self.dots)}")
        self.tactor_count = len(self.dots)
        url = urlparse(self.config["url"])
        if url.scheme != "ws" or not url.hostname:
            raise ValueError(f"url {self.config['url']!r} must be ws://HOST:PORT/v2/feedbacks")
        if url.hostname not in LOOPBACK and not self.config["allow_remote"]:
            raise ValueError(f"url {self.config['url']!r} is not on this machine; the Player runs locally "
                             f"(127.0.0.1); set allow_remote: true only for a Player you trust on the network")
        self.clock = clock
        self.positions = positions
        self.ws: Any = None
        self.player_twin: Any = None
        self._wanted: dict[str, dict[int, int]] = {p: {} for p in positions}    # position -> dot -> 0..100
        self._sent: dict[str, dict[int, int]] = {p: {} for p in positions}
        self._last_submit_s: dict[str, float] = {p: -1.0 for p in positions}
        self.active_keys: list[str] = []
        self.connected_positions: list[str] = []
        self.submissions = 0

    def _url(self) -> str:
        base = self.player_twin.url if self.player_twin is not None else self.config["url"]
        query = {k: self.config[k] for k in ("app_id", "app_name") if self.config[k]}
        return f"{base}?{urlencode(query)}" if query else base

    def open(self) -> None:
        from websockets.sync.client import connect
        if self.twin and self.player_twin is None:
            from haptics.devices.bhaptics_twin import PlayerTwin
            self.player_twin = PlayerTwin(self.positions)
        url = urlparse(self._url())
        try:
            sock = socket.create_connection((url.hostname, url.port or 80), timeout=1.0)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            # __enter__: the connection itself, in every websockets since 12 (17 warns on a bare connect())
            self.ws = connect(self._url(), sock=sock, proxy=None, compression=None, open_timeout=2.0,
                              ping_interval=None, close_timeout=0.5).__enter__()
        except (OSError, Exception) as exc:
            raise DeviceError(f"{self.name}: no bHaptics Player at {self.config['url']} ({exc}); start the "
                              f"bHaptics Player, or use twin: true") from exc
        self._sent = {p: {} for p in self.positions}
        self._last_submit_s = {p: -1.0 for p in self.positions}
        self.is_open = True

    def close(self) -> None:
        if self.ws is not None:
            try:
                for position in self.positions:
                    if any(self._sent[position].values()):
                        self._submit(position, {}, self.clock())
            except Exception:
                pass
            try:
                self.ws.close()
            except Exception:
                pass
            self.ws = None
        if self.player_twin is not None:
            self.player_twin.close()
            self.player_twin = None
        self.is_open = False

    def send(self, intensities: dict[int, float]) -> None:
        wanted: dict[str, dict[int, int]] = {p: {} for p in self.positions}
        for tactor, level in intensities.items():
            if 0 <= tactor < len(self.dots) and level > 0:
                position, dot = self.dots[tactor]
                wanted[position][dot] = max(1, min(100, round(level * 100)))
        self._wanted = wanted
        self.frames += 1
        self._flush(self.clock())

    def all_off(self) -> None:
        self._wanted = {p: {} for p in self.positions}
        now = self.clock()
        for position in self.positions:      # off now, whatever the rate: stopping wins
            if self._sent[position] or self._last_submit_s[position] < 0:
                self._submit(position, {}, now)

    def _submit(self, position: str, dots: dict[int, int], now: float) -> None:
        points = [{"index": i, "intensity": v} for i, v in sorted(dots.items())]
        if not points:       # an explicit off for the dots that were on
            points = [{"index": i, "intensity": 0} for i in sorted(self._sent[position])]
        message = {"Submit": [{"Type": "frame", "Key": f"magupta-{self.name}-{position}",
                               "Frame": {"position": position, "dotPoints": points,
                                         "durationMillis": HOLD_MS if dots else round(MIN_SUBMIT_S * 1000)}}]}
        if self.ws is None:
            raise DeviceError(f"{self.name}: not connected")
        try:
            self.ws.send(json.dumps(message, separators=(",", ":")))
        except Exception as exc:
            raise DeviceError(f"{self.name}: the Player went away ({exc})") from exc
        self._sent[position] = dict(dots)
        self._last_submit_s[position] = now
        self.submissions += 1

    def _flush(self, now: float) -> None:
        for position in self.positions:
            wanted = self._wanted[position]
            due = self._last_submit_s[position] + MIN_SUBMIT_S
            changed = wanted != self._sent[position]
            refresh = bool(wanted) and now >= due
            if (changed and now >= due - 1e-4) or refresh:
                self._submit(position, wanted, now)

    def tick(self, now_s: float) -> None:
        self._flush(self.clock())
        self._read()

    def _read(self) -> None:
        if self.ws is None:
            return
        while True:
            try:
                message = self.ws.recv(timeout=0)
            except TimeoutError:
                return
            except Exception as exc:
                raise DeviceError(f"{self.name}: the Player went away ({exc})") from exc
            try:
                status = json.loads(message)
                self.active_keys = list(status.get("ActiveKeys", []))
                self.connected_positions = list(status.get("ConnectedPositions", []))
            except (ValueError, AttributeError, TypeError):
                continue

    def next_tick_s(self) -> float:
        due = float("inf")
        for position in self.positions:
            if self._wanted[position] or self._wanted[position] != self._sent[position]:
                due = min(due, self._last_submit_s[position] + MIN_SUBMIT_S)
        return due

    @classmethod
    def probe(cls) -> str:
        try:
            import websockets  # noqa: F401
        except ImportError:
            return "library missing: websockets"
        try:
            with socket.create_connection(("127.0.0.1", 15881), timeout=0.2):
                return "usable (a bHaptics Player answers on 127.0.0.1:15881)"
        except OSError:
            return "device not found: no bHaptics Player on 127.0.0.1:15881 (start the Player; twin: true simulates)"

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out.update({"submissions": self.submissions, "connected_positions": self.connected_positions})
        return out
