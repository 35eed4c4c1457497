"""Soak: an hour of autoplay on the default rig; memory must level off, no queue may grow, every file must read.

    python -m bench soak                        # the full hour of game time (opt-in: not in `python -m bench`)
    python -m bench.soak --game-seconds 300     # shorter
    MAGUPTA_SOAK_GAME_S=300 python -m bench soak

The game runs in a subprocess (``main.py --headless --autoplay --autoplay-loop``), its tour repeated round after
round until ``--seconds`` of game time on the stepped clock. Inside it `game.soak_probe.SoakProbe` writes a sample
every :data:`SAMPLE_EVERY_S` game seconds: resident memory and the size of every container of the input side
(graph nodes, bus, recorders: ``queues``) and of the game's long-lived services (``buffers``), the live
instances of the project's classes and what Panda3D holds (nodes, textures, tasks); outside, this
process polls the child's resident memory for its peak. After a warm-up of :data:`WARM_UP_S` game seconds the
median memory of the last 10 % of samples is compared with the first 10 % (goal: under
:data:`GROWTH_LIMIT_PCT` %); a container grows when its median over the last 10 % exceeds its maximum over the
first 10 %. At the end every file of the session folder is read back: ``events.jsonl`` line by line,
``signals.csv`` and ``movements_*.csv`` cell by cell, ``input.mgrec`` replayed with ``python -m input_plugins
replay``, ``pois.c3d`` opened with ezc3d, ``profile.yaml`` loaded by the game's own profile store.

One JSON object on stdout; a tqdm bar of game seconds on stderr.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
GAME_S = 3600.0              # one hour of game time
WARM_UP_S = 300.0            # memory before this is start-up (imports, first scenes, caches), not growth
SAMPLE_EVERY_S = 10.0
GROWTH_LIMIT_PCT = 5.0
WINDOW = 0.10                # the first and last tenth of the samples after warm-up are compared
CURVE_POINTS = 60
PATIENT = "demo"
EVENTS = ("gait.heel_strike",)   # signals.csv columns holding a word (the heel's side), not a number


# --- the run -------------------------------------------------------------------------------------------------
def play(folder: Path, game_s: float, rig: Path | None = None) -> tuple[list[dict], float, float, float]:
    """Run the looping autoplay for ``game_s`` game seconds with its data in ``folder``; return the probe's samples,
    the wall seconds, the game's CPU seconds and its peak resident memory seen from outside (MB). Raises
    RuntimeError if the game fails."""
    stats, log_path = folder / "stats.jsonl", folder / "game.log"
    command = [sys.executable, str(ROOT / "main.py"), "--headless", "--autoplay", "--autoplay-loop",
               "--data-dir", str(folder / "data"), "--seconds", str(game_s), "--soak-stats", str(stats),
               "--soak-every", str(SAMPLE_EVERY_S)] + (["--rig", str(rig)] if rig else [])
    started, cpu_before = time.monotonic(), _children_cpu_s()
    peak_mb = 0.0
    with open(log_path, "w") as log, tqdm(total=round(game_s), unit="game-s", desc="soak", file=sys.stderr) as bar:
        child = subprocess.Popen(command, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                 env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
        while child.poll() is None:
            time.sleep(1.0)
            peak_mb = max(peak_mb, _rss_of(child.pid))
            samples = read_samples(stats)
            if samples:
                bar.update(min(round(game_s), round(samples[-1]["game_s"])) - bar.n)
        bar.update(round(game_s) - bar.n if child.returncode == 0 else 0)
    wall_s, cpu_s = time.monotonic() - started, _children_cpu_s() - cpu_before
    if child.returncode != 0:
        tail = log_path.read_text(errors="replace")[-3000:]
        raise RuntimeError(f"the game exited with {child.returncode}; the end of its output:\n{tail}")
    return read_samples(stats), wall_s, cpu_s, peak_mb


def _children_cpu_s() -> float:
    """CPU seconds (user + system) of the waited-for child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _rss_of(pid: int) -> float:
    """The resident memory of ``pid`` in MB, 0 when it is gone (psutil when installed, else /proc)."""
    try:
        import psutil
        try:
            return psutil.Process(pid).memory_info().rss / 1e6
        except psutil.Error:
            return 0.0
    except ImportError:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024 / 1e6
        except OSError:
            pass
        return 0.0


def read_samples(path: Path) -> list[dict]:
    """The probe's complete lines (the one being written may be torn)."""
    if not path.exists():
        return []
    samples = []
    for line in path.read_text().splitlines():
        try:
            samples.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return samples


# --- the analysis --------------------------------------------------------------------------------------------
def windows(samples: list[dict], warm_up_s: float) -> tuple[list[dict], list[dict]]:
    """The first and the last :data:`WINDOW` of the samples taken after ``warm_up_s`` (at least one each); the
    sample taken as the game exits is left out (the session's closing work is not the run's memory)."""
    after = [s for s in samples if s["game_s"] >= warm_up_s and not s.get("at_exit")]
    if not after:
        return [], []
    n = max(1, round(len(after) * WINDOW))
    return after[:n], after[-n:]


def memory_summary(samples: list[dict], warm_up_s: float) -> dict[str, Any]:
    """The thinned curve ``[game_s, rss_mb]`` and the growth of the median after warm-up, last tenth vs first. The
    memory is the game's process and its children's (``children_rss_mb``: the tracker's process), so memory moved
    into a child is still counted; the game's process alone is given beside it.

    >>> s = [{"game_s": t, "rss_mb": 100.0 + (t >= 50) * 2, "children_rss_mb": 100.0} for t in range(0, 101, 10)]
    >>> summary = memory_summary(s, 0)
    >>> summary["growth_pct"], summary["game_process_only"]["growth_pct"]
    (1.0, 2.0)
    """
    own = _memory_growth(samples, warm_up_s)
    samples = [{**s, "rss_mb": s["rss_mb"] + s.get("children_rss_mb", 0.0)} for s in samples]
    summary = _memory_growth(samples, warm_up_s)
    summary["game_process_only"] = {k: own[k] for k in ("first_median_mb", "last_median_mb", "growth_pct")
                                    if k in own}
    return summary


def _memory_growth(samples: list[dict], warm_up_s: float) -> dict[str, Any]:
    first, last = windows(samples, warm_up_s)
    at_exit = [s["rss_mb"] for s in samples if s.get("at_exit")]
    samples = [s for s in samples if not s.get("at_exit")]
    step = max(1, -(-len(samples) // CURVE_POINTS))
    curve = [[s["game_s"], s["rss_mb"]] for s in samples[::step]]
    if samples and curve[-1][0] != samples[-1]["game_s"]:
        curve.append([samples[-1]["game_s"], samples[-1]["rss_mb"]])
    summary: dict[str, Any] = {"samples": curve, "samples_taken": len(samples),
                               "at_exit_mb": at_exit[-1] if at_exit else None}
    if first:
        start = statistics.median(s["rss_mb"] for s in first)
        end = statistics.median(s["rss_mb"] for s in last)
        summary.update(first_median_mb=round(start, 1), last_median_mb=round(end, 1),
                       growth_pct=round((end - start) / start * 100, 2),
                       first_window_game_s=[first[0]["game_s"], first[-1]["game_s"]],
                       last_window_game_s=[last[0]["game_s"], last[-1]["game_s"]])
        if all("python_objects" in s for s in first + last):
            objects = [statistics.median(s["python_objects"] for s in w) for w in (first, last)]
            summary["python_objects_first_last"] = [int(v) for v in objects]
    return summary


def container_summary(samples: list[dict], key: str, warm_up_s: float) -> dict[str, Any]:
    """Per container of ``key`` ("queues" or "buffers"): ``[max over the first tenth, max over the last]`` after
    warm-up, and those that grow (median of the last tenth above the first tenth's maximum) with their rate in
    items per game hour. A container missing from a sample counts as empty there. One that grows but has a bound
    (a deque's ``maxlen``, in the samples' ``bounds``) it stays within is ``filling_to_bound`` instead: it cannot
    grow without limit.

    >>> s = [{"game_s": t, "queues": {"q": 3, "log": t, "recent": t}, "bounds": {"recent": 500}}
    ...      for t in range(0, 101, 10)]
    >>> summary = container_summary(s, "queues", 0)
    >>> summary["growing"], summary["filling_to_bound"]
    ({'log': 3600.0}, {'recent': {'per_hour': 3600.0, 'bound': 500}})
    """
    first, last = windows(samples, warm_up_s)
    names = sorted({name for s in first + last for name in s.get(key, {})})
    maxima, growing = {}, {}
    for name in names:
        early = [s.get(key, {}).get(name, 0) for s in first]
        late = [s.get(key, {}).get(name, 0) for s in last]
        maxima[name] = [max(early), max(late)]
        if statistics.median(late) > max(early):
            span_s = statistics.median(s["game_s"] for s in last) - statistics.median(s["game_s"] for s in first)
            rate = (statistics.median(late) - statistics.median(early)) / span_s * 3600 if span_s > 0 else None
            growing[name] = None if rate is None else round(rate, 1)
    bounds: dict[str, int] = {}
    for sample in samples:
        bounds.update(sample.get("bounds", {}))
    filling = {name: {"per_hour": rate, "bound": bounds[name]} for name, rate in growing.items()
               if name in bounds and maxima[name][1] <= bounds[name]}
    growing = {name: rate for name, rate in growing.items() if name not in filling}
    return {"maxima_first_last": maxima, "growing": growing, "filling_to_bound": filling}


# --- the files -----------------------------------------------------------------------------------------------
def check_events(path: Path) -> dict[str, Any]:
    kinds: dict[str, int] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        try:
            kind = json.loads(line)["kind"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"line {number} is not an event: {exc}") from None
        kinds[kind] = kinds.get(kind, 0) + 1
    return {"events": sum(kinds.values()), "rounds": kinds.get("autoplay_round", 0) + 1,
            "stopped": kinds.get("stopped", 0), "stalled": kinds.get("stalled", 0)}


def check_csv(path: Path, numeric: bool) -> dict[str, Any]:
    """Every row as wide as the header; with ``numeric`` every cell a number or empty, times not going back."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if not header:
            raise ValueError("no header")
        rows, last_t = 0, -float("inf")
        for number, row in enumerate(reader, 2):
            if len(row) != len(header):
                raise ValueError(f"line {number} has {len(row)} cells, the header {len(header)}")
            if numeric:
                try:
                    t_s = float(row[0])
                    for cell, name in zip(row[1:], header[1:], strict=True):
                        if cell and not name.startswith(EVENTS):
                            float(cell)
                except ValueError as exc:
                    raise ValueError(f"line {number}: {exc}") from None
                if t_s < last_t:
                    raise ValueError(f"line {number}: time {t_s} before {last_t}")
                last_t = t_s
            elif row[-1]:
                json.loads(row[-1])          # the "extra" column
            rows += 1
    return {"rows": rows, "columns": len(header)}


def check_recording(path: Path) -> dict[str, Any]:
    """Replayed the way a clinic would: ``python -m input_plugins replay FILE --speed 0``."""
    done = subprocess.run([sys.executable, "-m", "input_plugins", "replay", str(path), "--speed", "0", "--quiet"],
                          cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"replay failed: {done.stderr.strip()[-500:]}")
    result = json.loads(done.stdout)
    if result["replayed"] != result["samples"] or result["dropped"]:
        raise ValueError(f"replayed {result['replayed']} of {result['samples']}, dropped {result['dropped']}")
    return {"samples": result["samples"], "duration_s": result["duration_s"]}


def check_c3d(path: Path) -> dict[str, Any]:
    import ezc3d
    c3d = ezc3d.c3d(str(path))
    points = c3d["data"]["points"]
    return {"labels": list(c3d["parameters"]["POINT"]["LABELS"]["value"]), "frames": int(points.shape[2])}


def check_session(folder: Path) -> dict[str, Any]:
    """Each file of the session folder read as what it is; ``{"name": {...figures} or {"error": ...}}``."""
    checked: dict[str, Any] = {}
    for path in sorted(folder.iterdir()):
        name = path.name
        try:
            if name == "events.jsonl":
                checked[name] = check_events(path)
            elif name == "signals.csv":
                checked[name] = check_csv(path, numeric=True)
            elif name.startswith("movements_") and name.endswith(".csv"):
                checked[name] = check_csv(path, numeric=False)
            elif name.endswith(".mgrec"):
                checked[name] = check_recording(path)
            elif name.endswith(".c3d"):
                checked[name] = check_c3d(path)
            elif name.endswith(".json"):
                checked[name] = {"keys": len(json.loads(path.read_text(encoding="utf-8")))}
            else:
                checked[name] = {"bytes": len(path.read_bytes()), "read_as": "bytes only"}
        except Exception as exc:     # any failure to read is the finding, named with its file
            checked[name] = {"error": f"{type(exc).__name__}: {exc}"}
    return checked


def check_profile(data: Path) -> dict[str, Any]:
    from profiles.store import ProfileStore
    try:
        profile = ProfileStore(data).load(PATIENT)
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"history": len(profile.history), "baselines": len(profile.baselines)}


# --- the benchmark -------------------------------------------------------------------------------------------
def run(game_seconds: float | None = None, rig: Path | None = None, keep: Path | None = None) -> dict[str, Any]:
    """The soak for ``game_seconds`` (default ``$MAGUPTA_SOAK_GAME_S`` or :data:`GAME_S`). With ``keep`` the game's
    data, its output and the probe's samples stay in that folder; otherwise in a temporary one."""
    game_s = float(game_seconds or os.environ.get("MAGUPTA_SOAK_GAME_S") or GAME_S)
    # A short run (a test) has no five minutes to spare: its warm-up is a third of it, and its growth means little.
    warm_up_s = WARM_UP_S if game_s >= 3 * WARM_UP_S else game_s / 3
    with tempfile.TemporaryDirectory(prefix="magupta-soak-") as tmp:
        folder = Path(keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        samples, wall_s, cpu_s, peak_mb = play(folder, game_s, rig)
        data = folder / "data"
        sessions = sorted((data / "patients" / PATIENT / "sessions").iterdir())
        files = check_session(sessions[-1])
        files["profile.yaml"] = check_profile(data)
    memory = memory_summary(samples, warm_up_s)
    queues = container_summary(samples, "queues", warm_up_s)
    buffers = container_summary(samples, "buffers", warm_up_s)
    live = container_summary(samples, "live", warm_up_s)["growing"]       # instances, not items, but the same test
    panda = container_summary(samples, "panda", warm_up_s)
    unreadable = sorted(name for name, figures in files.items() if "error" in figures)
    required = {"events.jsonl", "signals.csv", "input.mgrec", "pois.c3d", "profile.yaml"}
    missing = sorted(required - set(files))
    growth = memory.get("growth_pct")
    return {
        # On a shared machine wall time depends on the neighbours; CPU time says what the run itself needs.
        "game_seconds": game_s, "wall_seconds": round(wall_s, 1), "game_s_per_wall_s": round(game_s / wall_s, 3),
        "game_cpu_seconds": round(cpu_s, 1), "game_s_per_cpu_s": round(game_s / cpu_s, 3) if cpu_s else None,
        "warm_up_game_s": round(warm_up_s, 1), "sample_every_game_s": SAMPLE_EVERY_S,
        "rounds": files.get("events.jsonl", {}).get("rounds"),
        "memory": {**memory, "peak_mb_outside": round(peak_mb, 1), "goal_growth_pct": GROWTH_LIMIT_PCT},
        "queues": queues, "buffers": buffers, "live_instances_growing": live, "panda": panda,
        "files": files, "files_unreadable": unreadable, "files_missing": missing,
        "meets_goal": {"memory": growth is not None and growth < GROWTH_LIMIT_PCT,
                       "queues": not queues["growing"], "files": not unreadable and not missing},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.split("\n")[0])
    parser.add_argument("--game-seconds", type=float, default=None, help=f"game time to play (default {GAME_S:.0f})")
    parser.add_argument("--rig", type=Path, help="input rig file (default rigs/simulated.yaml)")
    parser.add_argument("--keep", type=Path, help="keep the game's data, output and samples in this folder")
    args = parser.parse_args(argv)
    if args.game_seconds is not None and args.game_seconds <= 0:
        parser.error("--game-seconds must be positive")
    print(json.dumps(run(args.game_seconds, args.rig, args.keep), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
