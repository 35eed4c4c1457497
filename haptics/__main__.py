"""``python -m haptics``: check a saltation pattern, stop every running haptic output, list the devices.

    python -m haptics saltation --arm-length-m 0.6 --speed-m-s 0.3 --pulse-ms 50 --pulses-per-tactor 2 --tactors 3
    python -m haptics saltation --arm-length-m 0.6 --speed-m-s 0.3 --pulse-ms 50 --pulses-per-tactor 2 --direction up
    python -m haptics stop [--reason "patient uncomfortable"]     # every motor of every running game off, now
    python -m haptics stop --release                              # let them run again
    python -m haptics list                                        # device types, whether usable here, what runs

Each prints one JSON object on stdout; a bad value exits 2 with one line on stderr saying what to change.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Any, NoReturn

from haptics.devices.base import DEVICE_TYPES, device_class
from haptics.modes.saltation import DIRECTIONS, saltation_interval_ms, saltation_schedule
from haptics.safety import RUN_DIR_ENV, release_stop, request_stop, run_dir, running_outputs, stop_requested


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"python -m haptics: {message}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m haptics", description="haptic feedback: patterns, emergency stop, devices")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("saltation", help="the interval (eq. 6.1/6.2) and schedule of one stroke")
    s.add_argument("--arm-length-m", type=float, required=True, help="the movement's length, m")
    s.add_argument("--speed-m-s", type=float, required=True, help="the target speed, m/s")
    s.add_argument("--pulse-ms", type=float, required=True, help="t_pulse, 20-200 ms")
    s.add_argument("--pulses-per-tactor", type=int, required=True)
    s.add_argument("--tactors", type=int, help="how many tactors the stroke crosses (3 in the thesis)")
    s.add_argument("--calibration-factor", type=float, default=1.0, help="the patient's factor (eq. 6.2)")
    s.add_argument("--gap-ms", type=float, default=0.0, help="between one tactor's own pulses (default 0)")
    s.add_argument("--direction", choices=sorted(DIRECTIONS), help="one of the sleeve's seven strokes")
    for name, text in (("stop", "turn every motor of every running game off, now"),
                       ("list", "the device types, whether they can work here, the running outputs")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--run-dir", default=None, help="the folder running outputs watch (default: %(default)s)")
        if name == "stop":
            p.add_argument("--reason", default="python -m haptics stop")
            p.add_argument("--release", action="store_true", help="lift the stop: the games may buzz again")
    return parser


# the library's parameter names in its messages, as the flags a therapist typed
FLAGS = {"arm_length_m": "--arm-length-m", "speed_m_s": "--speed-m-s", "t_pulse_ms": "--pulse-ms",
         "pulses_per_tactor": "--pulses-per-tactor", "calibration_factor": "--calibration-factor", "gap_ms": "--gap-ms"}


def as_flags(message: str) -> str:
    """A library message with the parameter names the command line knows as flags.

    >>> as_flags("t_pulse_ms 10 must be within 20..200; tactors 1 ...")
    '--pulse-ms 10 must be within 20..200; tactors 1 ...'
    >>> as_flags("tactors 1 must be a whole number")
    '--tactors 1 must be a whole number'
    """
    message = re.sub(r"\b(" + "|".join(FLAGS) + r")\b", lambda m: FLAGS[m.group(1)], message)
    return re.sub(r"^tactors\b", "--tactors", message)


def _saltation(args: argparse.Namespace) -> dict[str, Any]:
    sequence = DIRECTIONS[args.direction] if args.direction else None
    tactors = args.tactors if args.tactors is not None else (len(sequence) if sequence else None)
    if tactors is None:
        raise ValueError("give --tactors N (or --direction, whose tactors are the sleeve's)")
    if sequence is not None and tactors != len(sequence):
        raise ValueError(f"--direction {args.direction} crosses {len(sequence)} tactors, not --tactors {tactors}")
    try:
        interval = saltation_interval_ms(args.arm_length_m, args.speed_m_s, args.pulse_ms, args.pulses_per_tactor,
                                         tactors, args.calibration_factor, args.gap_ms)
        schedule = saltation_schedule(args.arm_length_m, args.speed_m_s, args.pulse_ms, args.pulses_per_tactor,
                                      tactors, args.calibration_factor, args.gap_ms, sequence)
    except ValueError as exc:
        raise ValueError(as_flags(str(exc))) from exc
    return {"t_interval_ms": round(interval, 6), "schedule": list(schedule)}


def _list(folder: str | None) -> dict[str, Any]:
    devices = []
    for name in sorted(DEVICE_TYPES):
        try:
            cls = device_class(name)
            probe, description = cls.probe(), cls.description
        except Exception as exc:           # a library missing at import
            probe, description = f"unavailable: {type(exc).__name__}: {exc}", ""
        devices.append({"type": name, "description": description, "probe": probe})
    return {"devices": devices, "running": running_outputs(folder), "stop_flag": stop_requested(folder),
            "run_dir": str(run_dir(folder))}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "saltation":
            result = _saltation(args)
        elif args.command == "stop":
            if args.release:
                result = {"released": release_stop(args.run_dir), "run_dir": str(run_dir(args.run_dir))}
            else:
                flag = request_stop(args.reason, args.run_dir)
                running = [o.get("pid") for o in running_outputs(args.run_dir)]
                if not running:      # the game may watch another folder (another user, $XDG_RUNTIME_DIR unset)
                    print(f"python -m haptics stop: no running output is registered in {run_dir(args.run_dir)}; "
                          f"if a game buzzes, stop it with --run-dir (or ${RUN_DIR_ENV}) set to the folder its "
                          f"`python -m haptics list` shows, or with its own key", file=sys.stderr)
                result = {"stopped": True, "flag": str(flag), "running": running,
                          "note": "every running output turns its motors off within 0.05 s and refuses commands "
                                  "until `python -m haptics stop --release`"}
        else:
            result = _list(args.run_dir)
    except ValueError as exc:
        print(f"python -m haptics {args.command}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
