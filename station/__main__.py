"""``python -m station``: the station's secret, and a demo without the game.

    python -m station reset-secret --data-dir DIR       # a new secret, printed once; the old one stops working
    python -m station demo --data-dir DIR [--port 8765]  # the pages on a synthetic, moving feed (a fake game)
"""
from __future__ import annotations

import argparse
import importlib
import sys
import threading
from pathlib import Path
from typing import Any

from profiles.datadir import default_data_dir
from profiles.store import ProfileStore
from station.auth import reset
from station.demo import DemoGame
from station.hub import StationHub
from station.server import StationServer
from station.tls import tls_for


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m station", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    secret = commands.add_parser("reset-secret", help="make a new station secret and print it once")
    secret.add_argument("--data-dir", type=Path, default=None, help="the game's --data-dir (default: per user)")
    demo = commands.add_parser("demo", help="serve the station on a synthetic feed, without the game")
    demo.add_argument("--data-dir", type=Path, required=True,
                      help="where the secret (and a generated demo patient, if there is none) are kept")
    demo.add_argument("--host", default="127.0.0.1", help="address to listen on (not loopback: TLS)")
    demo.add_argument("--port", type=int, default=8765)
    demo.add_argument("--cert", type=Path, default=None, help="TLS certificate (PEM)")
    demo.add_argument("--key", type=Path, default=None, help="TLS key (PEM) of --cert")
    demo.add_argument("--patient", default=None, help="the patient to show (default: the first, or a generated one)")
    return parser


def _demo_patient(store: ProfileStore, wanted: str | None) -> tuple[str, str]:
    """(ID, alias) of the patient to show: ``wanted``, the first stored, or a generated one with sessions."""
    if wanted:
        profile = store.load_or_create(wanted, alias="Demo")
        return profile.patient, profile.alias
    found = store.profiles()
    if not found:
        cohort = importlib.import_module("profiles.cohort")    # numpy, only for a demo without patients
        print("station demo: writing a generated patient with four weeks of sessions…", flush=True)
        cohort.write_cohort(store.data_dir, cohort.CohortSpec(patients=1, weeks=4, cut_off=False))
        found = store.profiles()
    return found[0].patient, found[0].alias


def _demo(args: argparse.Namespace) -> int:
    store = ProfileStore(args.data_dir)
    patient, alias = _demo_patient(store, args.patient)

    def log(what: str, old: Any, new: Any, why: str) -> None:
        # As the game link does: every change into the profile's history, with who made it.
        profile = store.load(patient)
        profile.log(what, old, new, why=why)
        store.save(profile)

    hub = StationHub()
    game = DemoGame(hub, patient=patient, alias=alias, log=log)
    server = StationServer(hub, args.host, args.port, data_dir=args.data_dir, store=store, patient=patient,
                           tls=tls_for(args.host, args.cert, args.key))
    game.start()
    server.start()
    if server.secret_created:
        print(f"station secret (shown once, keep it): {server.secret_created}")
    if server.fingerprint:
        print(f"station certificate SHA-256: {server.fingerprint}")
    print(f"station demo for {patient} ({alias}) at {server.url}  (Ctrl-C stops)", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        game.stop()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "reset-secret":
        data_dir = args.data_dir or default_data_dir()
        secret = reset(data_dir)
        print(f"new station secret for {data_dir} (shown once, keep it): {secret}")
        print("A running station logs out everyone within a second; log in again with the new secret.")
        return 0
    try:
        return _demo(args)
    except ValueError as exc:
        print(f"station: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
