"""The input layer on its own: list plugins, run a rig (optionally serving it over TCP), record, replay.

    python -m input_plugins list
    python -m input_plugins run rigs/simulated.yaml --serve 127.0.0.1:5757 [--autopilot] [--seconds N]
    python -m input_plugins record rigs/simulated.yaml OUT.mgrec [--seconds N]
    python -m input_plugins replay OUT.mgrec [--speed 0] [--serve 127.0.0.1:5757]
    python -m input_plugins speech FILE.wav          # the spoken commands in a recording, as JSON
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from input_plugins.bus import SignalBus
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.recording import Recorder, ReplaySource
from input_plugins.registry import Registry
from input_plugins.rig import RigError, load_rig
from input_plugins.tcp import TcpServerSink, parse_address


def cmd_list(_args: argparse.Namespace) -> int:
    registry = Registry.discover()
    rows = []
    for name, info in sorted(registry.plugins.items()):
        kind = info.cls.kind if info.cls is not None and not info.problem else "?"
        description = info.cls.description if info.cls is not None and not info.problem else ""
        rows.append((name, kind, info.origin, info.status(), description))
    widths = [max(len(r[i]) for r in rows + [("plugin", "kind", "from", "status", "")]) for i in range(4)]
    headers = ("plugin", "kind", "from", "status")
    print("  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + "  what it does")
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:4], widths, strict=True)) + "  " + row[4])
    return 0


def _serve(graph: Graph, address: str | None) -> TcpServerSink | None:
    if not address:
        return None
    host, port = parse_address(address)
    server = TcpServerSink({"host": host, "port": port}, graph.sinks[0].context)
    for sink in graph.sinks:
        for child in sink.inputs:
            server.add_input(child)
    graph.sinks.append(server)
    graph.nodes.append(server)
    return server


def _loop(graph: Graph, seconds: float | None, quiet: bool, done: Callable[[], bool] = lambda: False) -> None:
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    started = last_report = time.monotonic()
    try:
        while not stop["now"] and not done():
            graph.poll()
            now = time.monotonic()
            if seconds is not None and now - started >= seconds:
                break
            if not quiet and now - last_report >= 1.0:
                last_report = now
                emitted = sum(s["emitted"] for s in graph.stats() if s["type"] != "bus")
                lost = [s["type"] for s in graph.stats() if s["lost"]]
                print(f"\r{now - started:6.1f} s  {emitted} samples  lost: {lost or 'none'}   ", end="",
                      file=sys.stderr, flush=True)
            time.sleep(0.002)
    except KeyboardInterrupt:
        pass


def cmd_run(args: argparse.Namespace, record_to: Path | None = None) -> int:
    context = Context(bus=SignalBus(), autopilot=args.autopilot)
    try:
        graph = load_rig(Path(args.rig), Registry.discover(), context)
    except RigError as exc:
        print(f"input_plugins: {exc}", file=sys.stderr)
        return 2
    try:
        server = _serve(graph, args.serve)
    except (ValueError, OSError) as exc:
        print(f"input_plugins: --serve {args.serve}: {exc}", file=sys.stderr)
        return 2
    recorder = Recorder(record_to, rig=str(args.rig)) if record_to else None
    if recorder:
        graph.tap(recorder.write)
    graph.open()
    if server is not None:
        print(f"serving on {server.address[0]}:{server.address[1]}", file=sys.stderr, flush=True)
    _loop(graph, args.seconds, args.quiet)
    graph.close()
    summary: dict[str, Any] = {"rig": str(args.rig), "nodes": graph.stats()}
    if recorder:
        recorder.close()
        summary["recorded_samples"] = recorder.count
        summary["recording"] = str(record_to)
    print(json.dumps(summary))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    context = Context(bus=SignalBus())
    source = ReplaySource({"path": str(args.file), "speed": args.speed}, context)
    graph = bus_graph([source], context, name="replay")
    server = _serve(graph, args.serve)
    graph.open()
    if source.lost:
        print(f"input_plugins: {source.last_error}", file=sys.stderr)
        return 2
    if server is not None:
        print(f"serving on {server.address[0]}:{server.address[1]}", file=sys.stderr, flush=True)
    _loop(graph, args.seconds, args.quiet, done=lambda: source.finished)
    graph.close()
    streams = sorted({s.stream for s in source.samples})
    span = source.samples[-1].time_s - source.samples[0].time_s if source.samples else 0.0
    print(json.dumps({"file": str(args.file), "samples": len(source.samples), "replayed": source.emitted,
                      "dropped": source.dropped, "duration_s": round(span, 3), "streams": streams}))
    return 0


def cmd_speech(args: argparse.Namespace) -> int:
    """Print one JSON object, ``{"commands": [{"word": "left", "end_s": 1.234}, ...]}``, for a recording
    of any rate, mono or stereo (16-bit PCM), so a clinic can check its microphone and room."""
    from input_plugins.plugins.speech import CommandSpotter, WavError, load_wav_16k
    try:
        audio = load_wav_16k(args.file)
    except WavError as exc:
        print(f"input_plugins: {exc}", file=sys.stderr)
        return 2
    spotter = CommandSpotter()
    try:
        commands = spotter.process(audio) + spotter.flush()
    finally:
        spotter.close()
    print(json.dumps({"commands": [{"word": c.word, "end_s": round(c.end_s, 3)} for c in commands]}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m input_plugins", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="every plugin, where it comes from, whether it is usable here")
    for name in ("run", "record"):
        sub = commands.add_parser(name, help=f"{name} a rig file")
        sub.add_argument("rig", type=Path)
        if name == "record":
            sub.add_argument("out", type=Path)
        sub.add_argument("--serve", metavar="HOST:PORT", help="serve the samples over TCP (127.0.0.1:PORT)")
        sub.add_argument("--seconds", type=float)
        sub.add_argument("--autopilot", action="store_true", help="the simulated patient moves by itself")
        sub.add_argument("--quiet", action="store_true")
    replay = commands.add_parser("replay", help="replay a recording")
    replay.add_argument("file", type=Path)
    replay.add_argument("--speed", type=float, default=1.0, help="1 = recorded speed, 0 = as fast as possible")
    replay.add_argument("--serve", metavar="HOST:PORT")
    replay.add_argument("--seconds", type=float)
    replay.add_argument("--quiet", action="store_true")
    speech = commands.add_parser("speech", help="the spoken commands in a WAV recording, as JSON")
    speech.add_argument("file", type=Path, help="16-bit PCM WAV, any rate, mono or stereo")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "list":
        return cmd_list(args)
    if args.command == "run":
        return cmd_run(args)
    if args.command == "record":
        return cmd_run(args, record_to=args.out)
    if args.command == "speech":
        return cmd_speech(args)
    return cmd_replay(args)


if __name__ == "__main__":
    sys.exit(main())
