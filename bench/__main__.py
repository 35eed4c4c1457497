"""Run every benchmark and print one JSON document: ``python -m bench [name ...]``.

Without names it runs :data:`BENCHMARKS`; :data:`OPT_IN` ones (the hour-long soak) run only when named.
"""
from __future__ import annotations

import json
import sys

from bench import (
    aruco,
    biosignals,
    calibration,
    frame_time,
    haptics,
    input_layer,
    interaction,
    markerless,
    optical,
    session_logging,
    soak,
    speech,
    station,
    tracking,
    worlds,
)

BENCHMARKS = {"frame_time": frame_time.run, "input_layer": input_layer.run, "speech": speech.run,
              "session_logging": session_logging.run, "biosignals": biosignals.run,
              "calibration": calibration.run, "tracking": tracking.run, "optical": optical.run,
              "haptics": haptics.run, "station": station.run, "interaction": interaction.run,
              "aruco": aruco.run, "markerless": markerless.run, "worlds": worlds.run}
OPT_IN = {"soak": soak.run}      # an hour of game time: `python -m bench soak`


def main(argv: list[str]) -> int:
    names = argv or list(BENCHMARKS)
    known = {**BENCHMARKS, **OPT_IN}
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown benchmarks {unknown}; known: {sorted(known)}", file=sys.stderr)
        return 2
    results = {name: known[name]() for name in names}
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
