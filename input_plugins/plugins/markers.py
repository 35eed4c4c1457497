"""Motion capture in the input graph: marker sources, the simulated tracker, and the skeleton tracker filter.

Every source emits ``mocap.points`` samples: an (n, 3) array of anonymous points in millimetres, one per capture
frame. `MocapTrackerNode` turns them into the movement signals the game reads (``gait.speed_kmh``, ``reach.*``,
``head.*`` ...; see `mocap.parameters.movement`) and the live skeleton posture (``mocap.pose``).

Rig snippets::

    - type: mocap_tracker                 # skeleton: from the file, or from the simulated tracker's calibration
      skeleton: patients/p01/skeleton.yaml
      inputs:
        - type: marker_source
          source: udp                     # file | udp | tcp | qualisys | natnet
          port: 5760

    - type: mocap_tracker                 # the default rig: the simulated patient seen by a simulated tracker
      inputs:
        - type: simulated_markers
          inputs:
            - type: simulated_patient
              publish_body: false

Network sources bind or connect on 127.0.0.1 unless told otherwise; the formats are in `mocap.stream`. NatNet is
unicast only (``source: natnet``, ``host`` the Motive machine): its multicast group is never joined. A source
that stops sending for ``stall_s`` is marked lost and reopened by the graph with backoff; a frame that does not
parse is dropped and counted.
"""
from __future__ import annotations

import logging
import socket
import time
from pathlib import Path

import numpy as np

from input_plugins.catalogue import unit_of
from input_plugins.node import Filter, NodeError, Param, Source
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

DEFAULT_PORTS = {"udp": 5760, "tcp": 5761, "qualisys": 22223, "natnet": 1510}
KINDS = ("file", "udp", "tcp", "qualisys", "natnet")
NATNET_KEEP_ALIVE_S = 1.0   # unicast NatNet: Motive keeps sending while the client says it is there
POINTS = "mocap.points"
SILENT_AFTER_S = 0.1        # the simulated tracker stops when the simulated patient stops publishing
SKELETON = "mocap.skeleton"


class MarkerSource(Source):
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
              "stall_s": Param(float, 1.0, "no frame for this long: the source is lost (and reopened)")}

    def open(self) -> None:
        kind = self.config["source"]
        if kind not in KINDS:
            raise NodeError(f"marker_source: source {kind!r} is not one of {', '.join(KINDS)}")
        self.frames_in = 0
        self._last_frame_s: float | None = None
        self._sock: socket.socket | None = None
        port = self.config["port"] or DEFAULT_PORTS.get(kind, 0)
        address = (self.config["host"], port)
        if kind == "file":
            from mocap.io import MocapInputError, read_points
            try:
                self._data = read_points(self.config["path"])
            except MocapInputError as error:
                raise NodeError(f"marker_source: {error}") from error
            if self._data.frames == 0:
                raise NodeError(f"marker_source: {self.config['path']} has no frames; record a trial first")
            self._started_s: float | None = None
            self._next = 0
        elif kind == "udp":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind(address)
            self._sock.setblocking(False)
        elif kind == "natnet":
            self._natnet_open(address)
        else:
            from mocap.stream import TcpFrames
            self._sock = socket.create_connection(address, timeout=2.0)
            self._sock.setblocking(False)
            self._tcp = TcpFrames()
            self._qtm = bytearray()
            if kind == "qualisys":
                self._qtm_start()

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname() if self._sock else ("", 0)

    def close(self) -> None:
        if self._sock is not None:
            if self.config["source"] == "qualisys":
                try:
                    from mocap.stream import qtm_command
                    self._sock.sendall(qtm_command("StreamFrames Stop"))
                except OSError:
                    pass
            self._sock.close()
            self._sock = None

    def _emit(self, now_s: float, points: np.ndarray) -> None:
        self.frames_in += 1
        self._last_frame_s = now_s
        self.emit(Sample(now_s, POINTS, points, "mm"))

    def poll(self, now_s: float) -> None:
        kind = self.config["source"]
        if kind == "file":
            self._poll_file(now_s)
            return
        if self._last_frame_s is None:
            self._last_frame_s = now_s
        if kind == "udp":
            self._poll_udp(now_s)
        elif kind == "natnet":
            self._poll_natnet(now_s)
        else:
            self._poll_stream(now_s, kind)
        if now_s - self._last_frame_s > self.config["stall_s"]:
            raise ConnectionError(f"marker_source: no frame from {kind} {self.config['host']} for "
                                  f"{self.config['stall_s']:g} s")

    def _poll_file(self, now_s: float) -> None:
        data = self._data
        if self._started_s is None:
            self._started_s = now_s
        due = int((now_s - self._started_s) * data.rate_hz) + 1
        for _ in range(min(due - self._next, 30)):       # never more than half a second of catching up
            if self._next >= data.frames:
                if not self.config["loop"]:
                    return
                self._started_s, self._next, due = now_s, 0, 1
            self._emit(now_s, data.points_mm[self._next])
            self._next += 1

    def _poll_udp(self, now_s: float) -> None:
        from mocap.stream import BadFrame, decode_frame
        for _ in range(64):
            try:
                datagram = self._sock.recv(65535)
            except BlockingIOError:
                return
            try:
                self._emit(now_s, decode_frame(datagram).points_mm)
            except BadFrame:
                self.dropped += 1

    def _read(self) -> bytes:
        try:
            data = self._sock.recv(1 << 16)
        except BlockingIOError:
            return b""
        if not data:
            raise ConnectionResetError("marker_source: the sender closed the connection")
        return data

    def _poll_stream(self, now_s: float, kind: str) -> None:
        data = self._read()
        if not data:
            return
        if kind == "tcp":
            self._tcp.feed(data)
            before = self._tcp.bad_frames
            for frame in self._tcp.frames():
                self._emit(now_s, frame.points_mm)
            self.dropped += self._tcp.bad_frames - before
            return
        self._qtm += data
        for kind_code, body in self._qtm_packets():
            self._qtm_packet(now_s, kind_code, body)

    # --- OptiTrack NatNet, unicast (DEVICES.md section 6) ---------------------------------------------
    def _natnet_open(self, server: tuple[str, int]) -> None:
        """A UDP socket on the interface that reaches the server; Connect goes to its command port, and the
        ServerInfo and the frames come back to this socket."""
        from mocap.stream import natnet_connect
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.connect(server)               # no packet is sent: this only picks the local interface
            local = probe.getsockname()[0]
        finally:
            probe.close()
        self._server = server
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._sock.bind((local, 0))
        self._sock.setblocking(False)
        wanted = self.config["natnet_version"]
        self._natnet_version = None
        if wanted:
            try:
                major, minor = (int(x) for x in wanted.split(".")[:2])
            except ValueError as error:
                raise NodeError(f"marker_source: natnet_version {wanted!r} is not like 4.1") from error
            self._natnet_version = (major, minor)
        self._sock.sendto(natnet_connect(self._natnet_version or (4, 1)), server)
        self._keep_alive_s: float | None = None
        self.frames_before_server_info = 0

    def _poll_natnet(self, now_s: float) -> None:
        from mocap.stream import (NATNET_FRAME, NATNET_HEADER, NATNET_SERVER_INFO, BadFrame, natnet_connect,
                                  natnet_keep_alive, parse_natnet_frame, parse_natnet_server_info)
        for _ in range(64):
            try:
                datagram, sender = self._sock.recvfrom(1 << 16)
            except BlockingIOError:
                break
            if len(datagram) < NATNET_HEADER.size:
                self.dropped += 1
                continue
            message, _ = NATNET_HEADER.unpack_from(datagram)
            payload = datagram[NATNET_HEADER.size:]
            try:
                if message == NATNET_SERVER_INFO:
                    if not self.config["natnet_version"]:
                        self._natnet_version = parse_natnet_server_info(payload)
                        log.info("marker_source: NatNet server %s speaks %d.%d", sender[0], *self._natnet_version)
                elif message == NATNET_FRAME:
                    if self._natnet_version is None:
                        self.frames_before_server_info += 1   # cannot be parsed without the version
                        self.dropped += 1
                        continue
                    frame = parse_natnet_frame(payload, self._natnet_version, self.config["scale_mm"])
                    self._emit(now_s, frame.points_mm)
            except BadFrame as error:
                self.dropped += 1
                log.debug("marker_source: dropped a NatNet packet: %s", error)
        if self._keep_alive_s is None or now_s - self._keep_alive_s >= NATNET_KEEP_ALIVE_S:
            self._keep_alive_s = now_s
            packet = natnet_keep_alive() if self._natnet_version else natnet_connect((4, 1))
            try:
                self._sock.sendto(packet, self._server)
            except OSError as error:
                raise ConnectionError(f"marker_source: cannot reach NatNet server {self._server}: {error}")

    # --- Qualisys QTM RT (DEVICES.md section 6) ---------------------------------------------------------
    def _qtm_start(self) -> None:
        """Greeting, protocol version, then ask for every frame's unlabelled 3D points."""
        from mocap.stream import QTM_COMMAND, qtm_command
        deadline = time.monotonic() + 2.0
        self._sock.setblocking(True)
        self._sock.settimeout(2.0)
        try:
            while time.monotonic() < deadline:
                self._qtm += self._sock.recv(4096)
                packets = list(self._qtm_packets())
                if any(k == QTM_COMMAND and b"connected" in body for k, body in packets):
                    break
            else:
                raise NodeError("marker_source: QTM did not greet (is this a QTM RT server?)")
            self._sock.sendall(qtm_command("Version 1.25"))
            self._sock.sendall(qtm_command("StreamFrames AllFrames 3DNoLabels"))
        except socket.timeout as exc:
            raise NodeError("marker_source: QTM did not answer within 2 s") from exc
        finally:
            self._sock.setblocking(False)

    def _qtm_packets(self):
        from mocap.stream import QTM_HEADER
        while len(self._qtm) >= QTM_HEADER.size:
            size, kind = QTM_HEADER.unpack_from(self._qtm)
            if size < QTM_HEADER.size or size > 1 << 24:
                # A corrupt size: nothing after it can be trusted; drop the buffer and count it.
                self.dropped += 1
                self._qtm.clear()
                return
            if len(self._qtm) < size:
                return
            body = bytes(self._qtm[QTM_HEADER.size:size])
            del self._qtm[:size]
            yield kind, body

    def _qtm_packet(self, now_s: float, kind: int, body: bytes) -> None:
        from mocap.stream import QTM_DATA, QTM_ERROR, BadFrame, parse_qtm_data
        if kind == QTM_DATA:
            try:
                self._emit(now_s, parse_qtm_data(body).points_mm)
            except BadFrame:
                self.dropped += 1
        elif kind == QTM_ERROR:
            log.warning("marker_source: QTM says %s", body.rstrip(b"\0").decode("ascii", "replace"))


class SimulatedMarkers(Filter):
    """The simulated patient seen by a simulated passive tracker (LAB artefacts): it follows ``body.state`` from
    the simulated_patient node and emits ``mocap.points`` at ``rate_hz``. When it opens it records the same
    subject's gym motion and calibrates it with the real calibration, and emits the skeleton (``mocap.skeleton``)
    for the tracker: the default rig's signals come out of the real calibration and tracking."""
    type_name = "simulated_markers"
    description = "a simulated optical tracker watching the simulated patient (mocap.points, calibrated once)"
    params = {"seed": Param(int, 23, "the simulated subject (body and marker layout; 23: 1.81 m, 36 markers)"),
              "rate_hz": Param(float, 60.0, "capture frames per second"),
              "calibration_s": Param(float, 10.0, "length of the simulated gym motion calibrated at start")}

    _skeletons: dict = {}            # per process: (seed, seconds) -> skeleton, calibrated once

    def open(self) -> None:
        from mocap.simulate.live import BodyState, LiveSubject
        self.subject = LiveSubject.from_seed(self.config["seed"])
        self.state = BodyState()
        self.skeleton = self._calibrated()
        self._last_s: float | None = None
        self._state_s: float | None = None
        self._announced = False

    def _calibrated(self):
        key = (self.config["seed"], self.config["calibration_s"])
        if key not in self._skeletons:
            from mocap.calibrate.pipeline import CalibrationOptions, calibrate
            from mocap.io import PointData
            from mocap.simulate.live import LAB
            from mocap.simulate.trial import simulate_trial
            from mocap.simulate.truth import truth_skeleton
            trial = simulate_trial(seed=self.config["seed"], motion="gym", seconds=self.config["calibration_s"],
                                   artefacts=LAB)
            result = calibrate(PointData(Path("simulated gym motion"), trial.rate_hz, [], trial.points_mm),
                               CalibrationOptions())
            if result.ok and result.skeleton.template == "full_body":
                skeleton = result.skeleton
                log.info("simulated_markers: calibrated the simulated subject (%.1f mm² error)", result.error_mm2)
            else:
                # Should the calibration refuse this subject, the game still runs on its true skeleton.
                log.warning("simulated_markers: calibration gave %s; tracking with the simulator's true skeleton",
                            result.problems or result.warnings or result.skeleton.template)
                skeleton = truth_skeleton(trial.body, trial.layout)
            self._skeletons[key] = skeleton
        return self._skeletons[key]

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == "body.state" and isinstance(sample.value, dict):
            from mocap.simulate.live import BodyState
            self.state = BodyState.from_value(sample.value)
            self._state_s = sample.time_s
        elif sample.stream.startswith("sim.") or sample.stream == "body.state":
            return
        else:
            self.emit(sample)            # speech, EMG and the rest pass through

    def poll(self, now_s: float) -> None:
        if not self._announced:
            self.emit(Sample(now_s, SKELETON, self.skeleton.to_dict()))
            self._announced = True
        period = 1.0 / self.config["rate_hz"]
        if self._state_s is not None and now_s - self._state_s > SILENT_AFTER_S:
            self._last_s = now_s      # the patient's sensors are unplugged (F8): the tracker sees nobody
            return
        if self._last_s is None:
            self._last_s = now_s - period
        steps = int((now_s - self._last_s) / period + 1e-9)
        for _ in range(min(steps, 6)):
            self._last_s += period
            self.emit(Sample(self._last_s, POINTS, self.subject.capture(self.state, period), "mm"))
        if steps > 6:
            self._last_s = now_s


class MocapTrackerNode(Filter):
    """The skeleton tracker on a ``mocap.points`` stream; emits the movement signals and ``mocap.pose``."""
    type_name = "mocap_tracker"
    description = "tracks a calibrated skeleton in mocap.points; emits gait, reach, head and pose signals"
    params = {"skeleton": Param(str, "", "skeleton YAML; empty: the one a simulated_markers input calibrates"),
              "walking_direction": Param(list, [], "treadmill direction in lab axes (default: where the subject "
                                                   "faced at calibration)"),
              "floor_mm": Param(float, 0.0, "floor height in lab coordinates")}

    def open(self) -> None:
        self.session = None
        if self.config["skeleton"]:
            from mocap.skeleton import SkeletonFileError, load_skeleton
            try:
                self._start(load_skeleton(self.config["skeleton"]), self.config["skeleton"])
            except SkeletonFileError as error:
                raise NodeError(f"mocap_tracker: {error}") from error

    def _start(self, skeleton, source: str) -> None:
        from mocap.track.session import TrackingSession
        direction = self.config["walking_direction"] or None
        self.session = TrackingSession(skeleton, source=source, walking_direction=direction,
                                       floor_mm=self.config["floor_mm"])
        self._skeleton_doc = skeleton.to_dict()

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == SKELETON:
            if self.session is None and isinstance(sample.value, dict):
                from mocap.skeleton import SkeletonFileError, skeleton_from_dict
                try:
                    self._start(skeleton_from_dict(sample.value, "the mocap.skeleton sample"), "simulated_markers")
                except SkeletonFileError as error:        # a skeleton we cannot track: say so, keep waiting
                    self.dropped += 1
                    self.last_error = str(error)
                    log.warning("mocap_tracker: %s", error)
            return
        if sample.stream != POINTS:
            self.emit(sample)
            return
        if self.session is None:
            self.dropped += 1          # points before any skeleton: nothing to track them with
            return
        try:
            frame, values = self.session.feed(sample.time_s, sample.value)
        except Exception:            # a tracking bug must not take the marker source down with it
            if not self.dropped:
                log.exception("mocap_tracker: a frame failed; it is dropped (and counted)")
            self.dropped += 1
            return
        if frame is None:
            self.dropped += 1
            return
        for name, value in values.items():
            self.emit(Sample(sample.time_s, name, value, unit_of(name)))
        if frame.tracking:
            self.emit(Sample(sample.time_s, "mocap.pose", pose_message(self.session, frame)))
        if self.session.frames == 1:
            self.emit(Sample(sample.time_s, SKELETON, self._skeleton_doc))

    def stats(self) -> dict:
        out = super().stats()
        if self.session is not None:
            out.update(self.session.summary())
        return out


def pose_message(session, frame) -> dict:
    """The posture for the avatar: root position (m, lab axes) and every segment's joint rotation as a
    quaternion (x, y, z, w) in lab axes; plain lists, so it crosses the TCP wire."""
    from scipy.spatial.transform import Rotation
    quats = Rotation.from_matrix(frame.relative).as_quat()
    names = session.model.segment_names
    return {"root_m": [round(float(v) / 1000, 5) for v in frame.origin_mm[session.model.root]],
            "joints": {name: [round(float(v), 6) for v in q] for name, q in zip(names, quats)}}

