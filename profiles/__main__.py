"""Patient profiles from the command line.

    python -m profiles list
    python -m profiles show P-0042
    python -m profiles export P-0042 P-0042.zip      # everything stored about the patient
    python -m profiles delete P-0042 --yes           # erase it
    python -m profiles report P-0042 --out report.pdf               (or .html)
    python -m profiles outcome P-0042 walk_6min_m --value 445 --date 2026-10-01 --phase pre
    python -m profiles outcome P-0042 sus --items 3 4 2 4 3 4 3 3 4 3 --phase post
    python -m profiles outcome P-0042 --list
    python -m profiles study P-0042 P-0043 P-0044 --out study.html   (or .pdf; key figures as JSON on stdout)
    python -m profiles cohort                        # a generated ten-patient cohort to try the study on

Every command takes ``--data-dir`` (default: the game's per-user data dir). Bad input exits with 2 and
says what to change.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from profiles.datadir import default_data_dir
from profiles.errors import ProfileError
from profiles.outcomes import INSTRUMENTS
from profiles.session_log import recover_sessions
from profiles.store import ProfileStore


def _parser() -> argparse.ArgumentParser:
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
            sub.add_argument("--out", type=Path, required=True, help="report.pdf or report.html")
    outcome = commands.add_parser("outcome", help="enter a clinical outcome (or --list them)",
                                  description="instruments: " + ", ".join(
                                      f"{k} ({v.label}{', ' + v.unit if v.unit else ''})"
                                      for k, v in INSTRUMENTS.items()))
    outcome.add_argument("patient")
    outcome.add_argument("instrument", nargs="?", help="e.g. walk_6min_m, pdi, pain_vas_cm, sus")
    given = outcome.add_mutually_exclusive_group()
    given.add_argument("--value", type=float, help="the score or measured value")
    given.add_argument("--items", type=float, nargs="+", help="a questionnaire's answers, item by item")
    outcome.add_argument("--date", help="YYYY-MM-DD (default today)")
    outcome.add_argument("--phase", choices=["pre", "post"], default="",
                         help="pre: before the weeks of gaming; post: after them")
    outcome.add_argument("--list", action="store_true", help="show the patient's outcomes instead")
    study = commands.add_parser("study", help="the group analysis of 7.5.1.4 over several patients")
    study.add_argument("patients", nargs="+")
    study.add_argument("--out", type=Path, required=True, help="study.html or study.pdf")
    cohort = commands.add_parser("cohort", help="write a generated cohort (known effects) into --data-dir")
    cohort.add_argument("--seed", type=int, default=23)
    cohort.add_argument("--patients", type=int, default=10)
    cohort.add_argument("--weeks", type=int, default=4)
    return parser


def _sessions(store: ProfileStore, patient: str) -> Path:
    """The patient's sessions folder, a session a crash cut off completed first (its pois.c3d rebuilt)."""
    folder = store.folder(patient) / "sessions"
    recover_sessions(folder)
    return folder


def _outcome(store: ProfileStore, args: argparse.Namespace) -> int:
    profile = store.load(args.patient)
    if args.list:
        if args.instrument or args.value is not None or args.items:
            print("profiles: --list shows the outcomes; leave out the instrument and the value", file=sys.stderr)
            return 2
        for entry in sorted(profile.outcomes, key=lambda e: (e["date"], e["instrument"])):
            spec = INSTRUMENTS[entry["instrument"]]
            print(f"{entry['date']}\t{entry['phase'] or '-'}\t{entry['instrument']}\t{entry['value']:g}"
                  f"{' ' + spec.unit if spec.unit else ''}\t{spec.label}")
        if not profile.outcomes:
            print(f"no outcomes yet for {args.patient}", file=sys.stderr)
        return 0
    if not args.instrument:
        print(f"profiles: name the instrument, one of {', '.join(INSTRUMENTS)} (or give --list)", file=sys.stderr)
        return 2
    if args.value is None and not args.items:
        print(f"profiles: give the score with --value V or the answers with --items A B ... ({args.instrument})",
              file=sys.stderr)
        return 2
    entry = profile.add_outcome(args.instrument, value=args.value, items=args.items, date=args.date,
                                phase=args.phase, who="python -m profiles outcome")
    store.save(profile)                         # atomic: the profile is whole before or after, never half
    print(json.dumps(entry))
    return 0


def _study(store: ProfileStore, args: argparse.Namespace) -> int:
    from profiles.study import build_study, key_figures, load_patients, print_progress

    if len(set(args.patients)) != len(args.patients):
        print("profiles: a patient is named twice in the study", file=sys.stderr)
        return 2
    for patient in args.patients:                         # every profile readable before any session is touched
        store.load(patient)
    for patient in args.patients:
        _sessions(store, patient)
    patients = load_patients(store, args.patients)
    out, result = build_study(patients, args.out, print_progress())
    print(json.dumps({"report": str(out), **key_figures(result)}, indent=2, default=str))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    data_dir = args.data_dir or default_data_dir()
    store = ProfileStore(data_dir)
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
            _sessions(store, args.patient)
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
            print(build_report(profile, _sessions(store, args.patient), args.out))
        elif args.command == "outcome":
            return _outcome(store, args)
        elif args.command == "study":
            return _study(store, args)
        elif args.command == "cohort":
            from profiles.cohort import CohortSpec, write_cohort
            cohort = write_cohort(data_dir, CohortSpec(patients=args.patients, weeks=args.weeks, seed=args.seed))
            print(" ".join(cohort.patients))
    except (ProfileError, ValueError, FileExistsError) as exc:   # OutcomeError is a ValueError
        print(f"profiles: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
