"""Run every benchmark and print one JSON document: ``python -m bench [name ...]``."""
from __future__ import annotations

import json
import sys

from bench import biosignals, calibration, frame_time, input_layer, session_logging, speech, tracking

BENCHMARKS = {"frame_time": frame_time.run, "input_layer": input_layer.run, "speech": speech.run,
              "session_logging": session_logging.run, "biosignals": biosignals.run,
              "calibration": calibration.run, "tracking": tracking.run}


def main(argv: list[str]) -> int:
    names = argv or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        print(f"unknown benchmarks {unknown}; known: {sorted(BENCHMARKS)}", file=sys.stderr)
        return 2
    results = {name: BENCHMARKS[name]() for name in names}
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
