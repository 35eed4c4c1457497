"""``marker_source``: 3D marker frames (``mocap.points``, an (n, 3) array in mm per capture frame) from one transport.

The rig type stays one name; its ``source`` parameter picks the class when the node is built, one small class
per transport::

    - type: marker_source
      source: udp                     # file | udp | tcp | qualisys | natnet
      port: 5760

====================  ==================================================  ===========================
``source``            class                                               default port
====================  ==================================================  ===========================
``file``              `input_plugins.devices.markers.file.FileMarkers`    (a C3D or TRC file)
``udp``, ``tcp``      `input_plugins.devices.markers.stream`              5760 (udp), 5761 (tcp)
``qualisys``          `input_plugins.devices.qtm.source.QtmMarkers`       22223
``natnet``            `input_plugins.devices.natnet.source.NatNetMarkers` 1510 (Motive's command port)
====================  ==================================================  ===========================

Network sources bind or connect on 127.0.0.1 unless told otherwise. NatNet is unicast only (``host`` the Motive
machine): its multicast group is never joined. A source that stops sending for ``stall_s`` is marked lost and
reopened by the graph with backoff; a frame that does not parse is dropped and counted. ``twin: true`` starts the
transport's twin on 127.0.0.1 (a simulated walk) and reads it as the real sender.

>>> type(MarkerSource({"source": "natnet"})).__name__, MarkerSource({"source": "natnet"}).type_name
('NatNetMarkers', 'marker_source')
"""
from __future__ import annotations

import socket
from typing import Any, ClassVar

import numpy as np

from input_plugins.node import Context, NodeError, Param, Source
from input_plugins.sample import Sample

POINTS = "mocap.points"
KINDS = ("file", "udp", "tcp", "qualisys", "natnet")
DEFAULT_PORTS = {"udp": 5760, "tcp": 5761, "qualisys": 22223, "natnet": 1510}


class MarkerSource(Source):
    """The rig's ``marker_source``: built as the class of its ``source``. Every transport shares these
    parameters (and reads the ones it needs), so a rig file written for one class reads the same for all."""

    type_name = "marker_source"
    description = ("3D marker frames (mocap.points, mm) from a C3D/TRC file, UDP/TCP (Magupta points), Qualisys QTM "
                   "or OptiTrack NatNet (unicast)")
    params = {"source": Param(str, "file", "file, udp, tcp, qualisys or natnet"),
              "path": Param(str, "", "C3D or TRC file (source: file)"),
              "loop": Param(bool, True, "play the file again from the start when it ends"),
              "host": Param(str, "127.0.0.1", "address to bind (udp) or connect to (tcp, qualisys, natnet)"),
              "port": Param(int, 0, "0: 5760 udp, 5761 tcp, 22223 qualisys, 1510 natnet (its command port)"),
              "natnet_version": Param(str, "", "NatNet bitstream, e.g. 4.1; empty: as the server's ServerInfo says"),
              "scale_mm": Param(float, 1000.0, "NatNet: millimetres per streamed unit (Motive streams metres)"),
              "stall_s": Param(float, 1.0, "no frame for this long: the source is lost (and reopened)"),
              "twin": Param(bool, False, "read the transport's twin on 127.0.0.1 (a simulated walk) instead")}
    transport: ClassVar[str] = ""       # the ``source`` this class reads; "" for the dispatcher itself
    # Each transport's class registers itself here when it is defined (the package imports them all), so this
    # module needs none of them: they build on it.
    by_source: ClassVar[dict[str, type[MarkerSource]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.transport:
            MarkerSource.by_source[cls.transport] = cls

    def __new__(cls, config: dict[str, Any] | None = None, context: Context | None = None) -> MarkerSource:
        if cls is MarkerSource:
            kind = (config or {}).get("source", "file")
            # An unknown source is built as the dispatcher itself, whose open() names the known ones: the rig
            # still loads, and the node is lost with the reason (as before the transports were split).
            chosen = MarkerSource.by_source.get(kind, MarkerSource) if isinstance(kind, str) else MarkerSource
            return super().__new__(chosen)
        return super().__new__(cls)

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        if self.transport:
            self.config["source"] = self.transport
        self.frames_in = 0

    def open(self) -> None:
        raise NodeError(f"marker_source: source {self.config['source']!r} is not one of {', '.join(KINDS)}")

    @property
    def stated_rate_hz(self) -> float | None:
        """The frame rate the source states (a file's own), or None when only its samples' times tell it."""
        return None

    def _emit_points(self, now_s: float, points_mm: np.ndarray) -> None:
        self.frames_in += 1
        self.emit(Sample(now_s, POINTS, points_mm, "mm"))


class NetworkMarkers(MarkerSource):
    """What the network transports share: the socket, the twin's life, and the stall that makes them lost."""

    _sock: socket.socket | None = None

    @property
    def address(self) -> tuple[str, int]:
        """Where the socket is bound (a UDP source's address to send to)."""
        return self._sock.getsockname()[:2] if self._sock is not None else ("", 0)

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise ConnectionError(f"marker_source: the {self.transport} socket is closed")
        return self._sock

    def _received(self) -> bytes:
        """What the connected socket holds now (``b""`` when nothing came); a closed connection raises."""
        try:
            data = self._socket().recv(1 << 16)
        except BlockingIOError:
            return b""
        if data == b"":
            raise ConnectionResetError("marker_source: the sender closed the connection")
        return data

    def _network_open(self) -> tuple[str, int]:
        """The address to bind or connect to; with ``twin: true`` the transport's twin is started first."""
        self.frames_in = 0
        self._last_frame_s: float | None = None
        self._twin = self.start_twin() if self.config["twin"] else None
        if self._twin is not None:
            return self._twin.address
        return self.config["host"], self.config["port"] or DEFAULT_PORTS[self.transport]

    def start_twin(self) -> Any:
        """The transport's twin (with ``address``, ``close()``), running."""
        raise NodeError(f"marker_source: {self.transport} has no twin")

    def _emit_points(self, now_s: float, points_mm: np.ndarray) -> None:
        self._last_frame_s = now_s
        super()._emit_points(now_s, points_mm)

    def _check_stall(self, now_s: float) -> None:
        if self._last_frame_s is None:
            self._last_frame_s = now_s
        if now_s - self._last_frame_s > self.config["stall_s"]:
            raise ConnectionError(f"marker_source: no frame from {self.transport} {self.config['host']} for "
                                  f"{self.config['stall_s']:g} s")

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
        twin, self._twin = getattr(self, "_twin", None), None
        if twin is not None:
            twin.close()
