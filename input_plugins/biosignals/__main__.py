"""Offline: the same chain over a recording.

    python -m input_plugins.biosignals process REC.csv --rate 1000 --emg raw --out OUT.csv
    python -m input_plugins.biosignals process ecg.txt --rate 1000 --ecg 0 --out hr.csv
    python -m input_plugins.biosignals process trial.c3d --emg EMG1,EMG2 --out emg.csv

Columns are named by header or by 0-based index; lines starting with '#' are comments. Writes
``time_s``, ``<COL>_rms`` per EMG column and, with ``--ecg``, ``heart_rate_bpm``; prints one JSON object.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.biosignals.filters import ecg_r_peaks, emg_envelope, heart_rate


class InputError(Exception):
    pass


def read_table(path: Path) -> tuple[list[str], np.ndarray, float | None]:
    """(column names, data rows, rate from the file if it says) from CSV/TXT or C3D analogs."""
    if path.suffix.lower() == ".c3d":
        import ezc3d
        try:
            c3d = ezc3d.c3d(str(path))
        except Exception as exc:
            raise InputError(f"{path} is not a readable C3D file ({exc})") from exc
        labels = list(c3d["parameters"]["ANALOG"]["LABELS"]["value"])
        analogs = c3d["data"]["analogs"][0].T
        return labels, analogs, float(c3d["parameters"]["ANALOG"]["RATE"]["value"][0])
    try:
        lines = [line for line in path.read_text(encoding="utf-8", errors="replace").splitlines()
                 if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise InputError(f"{path} cannot be read: {exc.strerror}") from exc
    if not lines:
        raise InputError(f"{path} holds no data rows")
    delimiter = "," if "," in lines[0] else ("\t" if "\t" in lines[0] else None)
    split = (lambda s: s.split(delimiter)) if delimiter else (lambda s: s.split())
    first = [c.strip() for c in split(lines[0])]
    try:
        [float(c) for c in first]
        names, body = [str(i) for i in range(len(first))], lines
    except ValueError:
        names, body = first, lines[1:]
    try:
        data = np.array([[float(c) for c in split(line)] for line in body])
    except ValueError as exc:
        raise InputError(f"{path}: a data row is not numbers ({exc})") from exc
    return names, data, None


def column(names: list[str], data: np.ndarray, wanted: str, path: Path) -> np.ndarray:
    if wanted in names:
        return data[:, names.index(wanted)]
    if wanted.isdigit() and int(wanted) < data.shape[1]:
        return data[:, int(wanted)]
    raise InputError(f"{path}: no column {wanted!r}; columns are {names}")


def process(path: Path, rate_hz: float | None, emg: list[str], ecg: str | None, out: Path,
            notch_hz: float | None = None) -> dict:
    names, data, file_rate = read_table(path)
    rate = rate_hz or file_rate
    if not rate:
        raise InputError(f"{path}: give the sampling rate with --rate")
    n = len(data)
    columns = {"time_s": np.arange(n) / rate}
    emg_summary: dict[str, dict[str, float]] = {}
    summary: dict[str, Any] = {"file": str(path), "samples": n, "rate_hz": rate, "emg": emg_summary}
    for name in emg:
        rms, _ = emg_envelope(column(names, data, name, path), rate, notch_hz=notch_hz)
        columns[f"{name}_rms"] = rms
        emg_summary[name] = {"rms_mean": round(float(rms.mean()), 4), "rms_max": round(float(rms.max()), 4)}
    if ecg is not None:
        peaks, _ = ecg_r_peaks(column(names, data, ecg, path), rate)
        columns["heart_rate_bpm"] = heart_rate(peaks, rate, n)
        summary["beats"] = int(len(peaks))
        summary["mean_heart_rate_bpm"] = (round(60.0 * rate / float(np.mean(np.diff(peaks))), 2) if len(peaks) > 1
                                          else None)
    with open(out, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(list(columns))
        for row in zip(*columns.values(), strict=True):
            writer.writerow(["" if np.isnan(v) else round(float(v), 5) for v in row])
    summary["out"] = str(out)
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m input_plugins.biosignals")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("process", help="EMG envelopes and heart rate of a recording")
    run.add_argument("recording", type=Path)
    run.add_argument("--rate", type=float, help="sampling rate in Hz (C3D files carry their own)")
    run.add_argument("--emg", default="", help="EMG columns, comma-separated (names or 0-based indices)")
    run.add_argument("--ecg", help="the ECG column")
    run.add_argument("--notch", type=float, help="mains notch in Hz (50 or 60)")
    run.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    emg = [c for c in args.emg.split(",") if c]
    if not emg and args.ecg is None:
        print("biosignals: name at least one --emg or an --ecg column", file=sys.stderr)
        return 2
    try:
        summary = process(args.recording, args.rate, emg, args.ecg, args.out, args.notch)
    except InputError as exc:
        print(f"biosignals: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
