"""Build the game: the input graph and its taps, the calibration capture, the simulator's controls, the scenes.

``build_app(options)`` is what ``main.py`` and the in-process tests call; ``build_inputs(options)`` is the input
side alone (a `game.inputs.GameInputs`), for a test that wants the graph without a window; ``build_haptics(options)``
the rig's haptic output (its ``outputs:``, beside ``graph:``), or None when the rig has none;
``build_station(options, hub)`` the therapist's station (``--station``), started, its address, secret and TLS
fingerprint said on stderr.
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from game.app import AppOptions, MaguptaApp, configure_panda
from game.calibration_service import CalibrationService
from game.inputs import GameInputs
from input_plugins.bus import SignalBus
from input_plugins.capture import SimulatedCapture, SimulatorControls, StreamCapture
from input_plugins.clock import SteppedClock, monotonic
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.keyboard import KeyState
from input_plugins.recording import Recorder
from input_plugins.registry import Registry
from input_plugins.rig import DEFAULT_RIG, RigError, load_rig, read_rig
from input_plugins.tcp import TcpClientSource, parse_address
from profiles.store import ProfileStore

MARKER_SOURCE = "marker_source"        # the rig type of a real tracker's stream (or a file): calibrated from


class StationError(Exception):
    """The therapist's station cannot be served as asked (a bad address, TLS files that do not load, a port in
    use); the message says which option to change."""


def build_app(options: AppOptions) -> MaguptaApp:
    """The game for ``options``: Panda3D configured, the inputs built, the scenes registered, and with
    ``options.station`` the therapist's station serving (started before the game, stopped when it quits).

    Raises ``input_plugins.rig.RigError`` for a rig that does not load, `StationError` for a station that cannot
    be served, and what `MaguptaApp` raises (a profile that does not load, a window that does not open)."""
    configure_panda(options)
    inputs = build_inputs(options)
    haptics = build_haptics(options)
    hub = server = None
    from scenes import SCENES  # after the PRC is set: the scenes' GUI reads it when first imported
    try:
        if options.station:
            from station.hub import StationHub
            hub = StationHub()
            server = build_station(options, hub)
        return MaguptaApp(options, inputs, SCENES, haptics=haptics, station_hub=hub, station_server=server)
    except BaseException:
        if haptics is not None:
            haptics.close()        # every motor off, the output thread stopped
        if server is not None:
            server.stop()
        raise


def station_address(text: str) -> tuple[str, int]:
    """``--station``'s HOST:PORT (or :PORT, or PORT: loopback) as (host, port); `ValueError` with an example.

    >>> station_address("127.0.0.1:8770"), station_address(":0"), station_address("[::1]:8770")
    (('127.0.0.1', 8770), ('127.0.0.1', 0), ('::1', 8770))
    """
    try:
        host, port = parse_address(text)
    except ValueError as exc:
        raise ValueError(f"{exc}; the station's address is HOST:PORT, e.g. 127.0.0.1:8770 (this machine only) "
                         "or 0.0.0.0:8770 (the clinic's network, with TLS)") from None
    host = host.strip("[]")
    if not host or any(c.isspace() for c in host):
        raise ValueError(f"{text!r}: no host; e.g. 127.0.0.1:8770")
    return host, port


def build_station(options: AppOptions, hub: Any) -> Any:
    """The station's web server for ``options.station`` on ``hub``, started; its address said on stderr, with the
    login secret when this start created it (shown this once, stored hashed) and the TLS certificate's fingerprint
    (to compare with what the tablet's browser shows)."""
    from station.auth import SecretError
    from station.server import StationServer
    from station.tls import tls_for
    try:
        host, port = station_address(str(options.station))
        # Off loopback TLS is required: the given pair, else the installation's self-signed certificate.
        tls = tls_for(host, options.station_cert, options.station_key)
        server = StationServer(hub, host=host, port=port, data_dir=Path(options.data_dir),
                               store=ProfileStore(Path(options.data_dir)), patient=options.patient, tls=tls)
        server.start()
    except (ValueError, OSError, SecretError) as exc:
        raise StationError(f"--station {options.station}: {exc}") from exc
    say = sys.stderr
    print(f"magupta: the therapist's station: {server.url}", file=say)
    if server.fingerprint:
        print(f"magupta: its TLS certificate's SHA-256 fingerprint: {server.fingerprint}", file=say)
    if server.secret_created:
        print(f"magupta: the station's login secret (shown this once, stored hashed): {server.secret_created}",
              file=say)
    say.flush()
    return server


def build_haptics(options: AppOptions) -> Any:
    """The haptic output of the rig's ``outputs:`` list (a `haptics.output.HapticOutput`, not started), or None: no
    list, or ``--connect`` (the input process owns no haptic device of ours). A bad entry is a `RigError` naming
    the rig file and the line."""
    if options.connect:
        return None
    path = Path(options.rig or DEFAULT_RIG)
    data = read_rig(path)
    outputs = data.get("outputs")
    if not outputs:
        return None
    if not isinstance(outputs, list):
        raise RigError(path, data.get("__line__"), "`outputs:` must be a list of haptic devices, e.g. "
                       "[{type: simulated_haptics, name: sleeve, tactors: 12}]")
    from haptics.rig_output import output_from_config
    try:
        return output_from_config([_plain(entry) for entry in outputs], source=str(path))
    except (ValueError, TypeError, KeyError) as exc:
        line = next((e.get("__line__") for e in outputs if isinstance(e, dict)), None)
        raise RigError(path, line, f"outputs: {exc}") from exc


def _plain(value: Any) -> Any:
    """A rig file's value without the loader's line numbers."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if k != "__line__"}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def build_inputs(options: AppOptions) -> GameInputs:
    """The input graph of ``--rig`` (or the ``--connect`` client) on a fresh bus, not yet opened, with the
    ``--record`` tap, the session's recording tap, the calibration capture and the simulator's controls."""
    clock = SteppedClock() if options.stepped_dt_s else monotonic
    bus = SignalBus(clock)
    keys = KeyState()
    graph = _graph(options, Context(clock=clock, bus=bus, keyboard=keys, autopilot=options.autoplay))
    recorder = None
    if options.record:
        recorder = Recorder(options.record, rig=str(options.connect or options.rig or DEFAULT_RIG))
        graph.tap(recorder.write)
    return GameInputs(clock=clock, bus=bus, keys=keys, graph=graph, record_input=recording_into(graph),
                      calibration=_calibration(graph.nodes), simulator=SimulatorControls.find(graph.nodes),
                      recorder=recorder)


def _graph(options: AppOptions, context: Context) -> Any:
    if options.connect:
        host, port = parse_address(options.connect)
        return bus_graph([TcpClientSource({"host": host, "port": port}, context)], context,
                         name=f"connect-{host}:{port}")
    return load_rig(Path(options.rig or DEFAULT_RIG), Registry.discover(), context)


def recording_into(graph: Any) -> Callable[[Path], Recorder]:
    """``record_input(path)``: a recording of every sample the graph emits from now on, into ``path``."""
    def record_input(path: Path) -> Recorder:
        recorder = Recorder(path, rig=graph.name)
        graph.tap(recorder.write)
        return recorder
    return record_input


def _calibration(nodes: list) -> CalibrationService:
    """A rig with a real tracker (``marker_source``) is recorded as it streams; otherwise the simulated patient's
    gym motion is captured by the simulated tracker."""
    markers = next((n for n in nodes if n.type_name == MARKER_SOURCE), None)
    if markers is not None:
        return CalibrationService(lambda seconds, _seed: StreamCapture(markers, seconds), source=MARKER_SOURCE)
    return CalibrationService(lambda seconds, seed: SimulatedCapture(seed=seed, seconds=seconds))
