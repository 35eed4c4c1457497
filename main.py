"""Start Magupta.

    python main.py                                  # the game on the simulated rig, in a window
    python main.py --headless --autoplay --screenshots shots --data-dir /tmp/magupta
    python main.py --patient P-0042 --resolution 1920x1080 --fullscreen
    python main.py --headless --autoplay --autoplay-loop --seconds 3600 --soak-stats stats.jsonl   # the soak
    python main.py --station                        # the therapist's station on http://127.0.0.1:8770
    python main.py --station 0.0.0.0:8770           # on the clinic's network: https, a self-signed certificate
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from profiles.datadir import DEMO_PATIENT_ID, default_data_dir, validate_patient_id

DEFAULT_STATION = "127.0.0.1:8770"       # loopback: this machine only, no TLS needed


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (320 <= width <= 7680 and 240 <= height <= 4320):
        raise argparse.ArgumentTypeError(f"{text!r}: width 320..7680 and height 240..4320")
    return width, height


def parse_station(text: str) -> str:
    """``--station``'s HOST:PORT, checked (PORT alone or :PORT means loopback), as the host reads it."""
    from input_plugins.tcp import parse_address
    try:
        host, port = parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{exc}; the station's address is HOST:PORT, e.g. {DEFAULT_STATION} (this "
                                         "machine only) or 0.0.0.0:8770 (the clinic's network, over TLS)") from None
    host = host.strip("[]")
    if not host or any(c.isspace() for c in host):
        raise argparse.ArgumentTypeError(f"{text!r} has no host; e.g. {DEFAULT_STATION}")
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="magupta", description="Magupta: a serious game for neck and back pain.")
    parser.add_argument("--headless", action="store_true", help="render offscreen with the software renderer")
    parser.add_argument("--autoplay", action="store_true", help="a scripted patient plays through every scene")
    parser.add_argument("--screenshots", type=Path, help="save a PNG of every scene visited here")
    parser.add_argument("--data-dir", type=Path, default=None, help=f"patient data (default {default_data_dir()})")
    parser.add_argument("--seconds", type=float,
                        help="stop after this long: game seconds with --autoplay (its stepped clock), else wall-clock")
    parser.add_argument("--patient", default=DEMO_PATIENT_ID, help="pseudonymous patient ID (never a real name)")
    parser.add_argument("--alias", default="", help="display name for a new profile (a nickname, not a real name)")
    parser.add_argument("--resolution", type=parse_resolution, default=None, help="WIDTHxHEIGHT, e.g. 1920x1080")
    parser.add_argument("--fullscreen", action="store_true")
    parser.add_argument("--minigames-dir", type=Path, action="append", default=[],
                        help="another folder of mini-games (repeatable)")
    parser.add_argument("--play", help="with --autoplay: only these mini-games, comma-separated ids")
    parser.add_argument("--rig", type=Path, help="input rig file (default rigs/simulated.yaml)")
    parser.add_argument("--connect", metavar="HOST:PORT",
                        help="read signals from `python -m input_plugins run RIG --serve HOST:PORT`")
    parser.add_argument("--record", type=Path, help="record every input sample the game receives to this file")
    parser.add_argument("--timing-json", type=Path, help="write per-scene frame timing (JSON) here on exit")
    parser.add_argument("--autoplay-dwell", type=int, default=4, help="frames autoplay stays in each scene")
    parser.add_argument("--render-every-frame", action="store_true",
                        help="with --autoplay: draw every frame, not only the screenshots (frame-time benchmark)")
    parser.add_argument("--autoplay-loop", action="store_true",
                        help="with --autoplay: start the tour again when it is done, until --seconds (soak benchmark)")
    parser.add_argument("--soak-stats", type=Path, metavar="FILE",
                        help="write memory and queue sizes every --soak-every game seconds here (JSON lines)")
    parser.add_argument("--soak-every", type=float, default=10.0, help="seconds between --soak-stats samples")
    parser.add_argument("--station", nargs="?", const=DEFAULT_STATION, type=parse_station, metavar="HOST:PORT",
                        help=f"serve the therapist's station (a web page) here; alone: {DEFAULT_STATION}, this "
                             "machine only; any other address is served over TLS")
    parser.add_argument("--station-cert", type=Path, metavar="CERT.pem",
                        help="with --station: the TLS certificate to serve (default: a self-signed one off loopback)")
    parser.add_argument("--station-key", type=Path, metavar="KEY.pem", help="with --station-cert: its private key")
    parser.add_argument("--ar", action="store_true",
                        help="desktop AR: the webcam of the rig's aruco_markers node behind the 3D scene, the world "
                             "origin on the table marker")
    parser.add_argument("--verbose", action="store_true")
    return parser


def has_display() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="magupta: %(message)s")
    if not args.headless and not has_display():
        print("magupta: no display found; run with --headless (e.g. python main.py --headless --autoplay "
              "--screenshots shots)", file=sys.stderr)
        return 2
    if args.autoplay_loop and not args.autoplay:
        print("magupta: --autoplay-loop repeats the scripted tour; add --autoplay", file=sys.stderr)
        return 2
    if (args.station_cert or args.station_key) and not args.station:
        print("magupta: --station-cert and --station-key go with --station HOST:PORT", file=sys.stderr)
        return 2
    if bool(args.station_cert) != bool(args.station_key):
        print("magupta: --station-cert and --station-key go together: give both, or neither for a self-signed "
              "certificate", file=sys.stderr)
        return 2
    try:
        validate_patient_id(args.patient)
    except ValueError as exc:
        print(f"magupta: --patient: {exc}", file=sys.stderr)
        return 2
    if args.connect:
        from input_plugins.tcp import parse_address
        try:
            parse_address(args.connect)
        except ValueError as exc:
            print(f"magupta: --connect: {exc}", file=sys.stderr)
            return 2
    from game.app import AppOptions
    from game.errors import ConfigError
    from host import build_app
    from host.build import StationError
    from input_plugins.rig import RigError
    from profiles.errors import ProfileError
    options = AppOptions(
        headless=args.headless, autoplay=args.autoplay, screenshots=args.screenshots,
        data_dir=args.data_dir or default_data_dir(), seconds=args.seconds, patient=args.patient, alias=args.alias,
        resolution=args.resolution or ((1024, 576) if args.headless else (1280, 720)), fullscreen=args.fullscreen,
        minigame_dirs=list(args.minigames_dir), timing_json=args.timing_json,
        autoplay_dwell_frames=args.autoplay_dwell, render_every_frame=args.render_every_frame or None, rig=args.rig,
        connect=args.connect, record=args.record, play=[p for p in (args.play or "").split(",") if p] or None,
        station=args.station, station_cert=args.station_cert, station_key=args.station_key, ar=args.ar)
    try:
        app = build_app(options)
    except (ConfigError, ProfileError, RigError, StationError) as exc:
        print(f"magupta: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        if "window" in str(exc).lower():
            print(f"magupta: could not open a window ({exc}); run with --headless", file=sys.stderr)
            return 2
        raise
    if args.autoplay_loop and app.director is not None:
        app.director.loop = True
    if args.soak_stats:
        from game.soak_probe import SoakProbe
        SoakProbe(app, args.soak_stats, every_s=args.soak_every).attach()
    app.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
