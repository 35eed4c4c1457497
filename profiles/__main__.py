"""Patient profiles from the command line.

    python -m profiles list
    python -m profiles show P-0042
    python -m profiles export P-0042 P-0042.zip      # everything stored about the patient
    python -m profiles delete P-0042 --yes           # erase it
    python -m profiles report P-0042 --out report.html   (or .pdf)

Every command takes ``--data-dir`` (default: the game's per-user data dir).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from profiles.datadir import default_data_dir
from profiles.errors import ProfileError
from profiles.store import ProfileStore


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m profiles", description="Magupta patient profiles")
    parser.add_argument("--data-dir", type=Path, default=None, help=f"default {default_data_dir()}")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="every patient: ID, alias, sessions")
    for name in ("show", "export", "delete", "report"):
        sub = commands.add_parser(name)
        sub.add_argument("patient")
        if name == "export":
            sub.add_argument("out", type=Path)
        if name == "delete":
            sub.add_argument("--yes", action="store_true", help="really erase every file of this patient")
        if name == "report":
            sub.add_argument("--out", type=Path, required=True, help="report.html or report.pdf")
    args = parser.parse_args(argv)
    store = ProfileStore(args.data_dir or default_data_dir())
    try:
        if args.command == "list":
            for profile in store.profiles():
                sessions = store.folder(profile.patient) / "sessions"
                count = len(list(sessions.iterdir())) if sessions.is_dir() else 0
                print(f"{profile.patient}\t{profile.alias}\t{count} sessions")
        elif args.command == "show":
            print(yaml.safe_dump(store.load(args.patient).to_dict(), sort_keys=False, allow_unicode=True))
        elif args.command == "export":
            store.load(args.patient)
            print(store.export(args.patient, args.out))
        elif args.command == "delete":
            if not args.yes:
                print(f"profiles: this erases every file of {args.patient}; add --yes to do it", file=sys.stderr)
                return 2
            store.delete(args.patient)
            print(f"erased {args.patient}")
        elif args.command == "report":
            from profiles.report import build_report
            profile = store.load(args.patient)
            print(build_report(profile, store.folder(args.patient) / "sessions", args.out))
    except (ProfileError, ValueError) as exc:
        print(f"profiles: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
