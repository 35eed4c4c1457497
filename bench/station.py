"""The therapist's station's cost to the game's frame: the game as a user runs it (headless, the default rig, the
wall clock, Lantern Lift running) with no station, then with the station serving 10 websocket clients that read
every update and one that connects and stops reading.

Each round runs the game in a process of its own (one ShowBase per process); the figure is the logic frame time as
`game.frame_timer` records it for the mini-game (logic + input, what the station's link adds to), median and p99,
over the measured window only (after the clients are connected). Baseline and station rounds alternate in the same
run (``ROUNDS`` of each), so a machine that slows down during the run weighs on both alike. The clients run in this
process with aiohttp, as browsers would in theirs: they log in, open ``/ws`` and count the snapshots they get.

Reported: median and p99 for both and the difference (goal: the station costs <= 0.2 ms of the median); the
updates per second each reading client got; the server's per-client queues sampled every half second (each client
has a slot of one snapshot and a bounded control queue: their maxima must stay bounded, the stalled client's too);
what became of the stalled client (its slot held at most one snapshot, the rest skipped and counted, and it was
dropped once a send blocked for the send timeout: its small receive buffer and the server's bounded send buffer make
the stall reach the server within seconds, not after megabytes). JSON on stdout, a tqdm bar on stderr.

    python -m bench.station                    # the lead registers it in `python -m bench` as ``station``
    python -m bench.station child OUT.json [--station] --warm-s 3 --measure-s 15   # one round's game (internal)
"""
from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import re
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
GOAL_MEDIAN_MS = 0.2
READERS = 10
MEASURE_S = 15.0
ROUNDS = 2
GAME = "lantern_lift"
#: per round, in this order: no station; the station serving nobody (the link's cost alone); 10 readers + 1 stalled
KINDS = ("baseline", "station_no_clients", "station")
#: the stalled client's kernel receive buffer, set before it connects (so the kernel does not grow it)
STALLED_RCVBUF_BYTES = 4096
STARTUP_TIMEOUT_S = 300.0       # a stall guard for a game's start on a busy machine, not a speed budget


# --- the game's side (a child process) ---------------------------------------------------------------------------
def child(out: Path, station: bool, measure_s: float) -> None:
    """Run the game live with Lantern Lift; with ``station`` serve it on loopback. Measure from the moment stdin
    says "go" for ``measure_s`` wall seconds, then write the figures to ``out``."""
    from game.app import AppOptions
    from host import build_app

    data = Path(tempfile.mkdtemp(prefix="magupta-bench-station-"))
    options = AppOptions(headless=True, data_dir=data, resolution=(640, 360), seconds=None,
                         station="127.0.0.1:0" if station else None)
    app = build_app(options)
    go = threading.Event()

    def wait_for_go() -> None:
        sys.stdin.readline()
        go.set()
    threading.Thread(target=wait_for_go, daemon=True).start()
    app.flow.go("Island")
    app.flow.go("MiniGame", game=GAME)
    label = f"minigame_{GAME}"
    print("ready", flush=True)
    while not go.is_set():                              # the clients connect meanwhile; the game plays on
        app.base.taskMgr.step()
        _keep_playing(app)
    app.timer.logic_ms[label].clear()
    server = app.station.server if app.station is not None else None
    samples: list[dict[str, Any]] = []
    started = time.monotonic()
    next_sample = started
    while time.monotonic() - started < measure_s:
        app.base.taskMgr.step()
        _keep_playing(app)
        if server is not None and time.monotonic() >= next_sample:
            next_sample += 0.5
            stats = server.stats()
            samples.append({"t_s": round(time.monotonic() - started, 2),
                            "clients": [{k: c[k] for k in ("name", "sent", "skipped", "queued_control", "slot_full")}
                                        for c in stats["clients"]],
                            "stalled": stats["stalled"]})
    logic = list(app.timer.logic_ms[label])
    result: dict[str, Any] = {"frames": len(logic), "logic_ms": logic, "wall_s": round(time.monotonic() - started, 3),
                              "scene_label": app.scene.label if app.scene is not None else None}
    if server is not None:
        result["server"] = {k: v for k, v in server.stats().items() if k != "clients"}
        result["server_samples"] = samples
        result["link"] = app.station.stats
    out.write_text(json.dumps(result))
    print("done", flush=True)
    app.quit()
    app.base.destroy()


def _keep_playing(app: Any) -> None:
    """Lantern Lift stays on: a game that ended (its time limit) is started again, outside the measured frames'
    figures (a scene change is a one-off frame the timer keeps apart)."""
    if app.flow.state == "Results":
        app.flow.go("MiniGame", game=GAME)


# --- the clients (this process) ----------------------------------------------------------------------------------
async def _login(session: Any, url: str, secret: str, name: str) -> None:
    async with session.post(url + "/login", data={"name": name, "secret": secret}, allow_redirects=False) as reply:
        if reply.status != 303:
            raise RuntimeError(f"login as {name} refused: HTTP {reply.status} {await reply.text()}")


async def _reader(url: str, secret: str, name: str, counts: dict[str, Any], stop: asyncio.Event,
                  connected: asyncio.Event) -> None:
    import aiohttp
    async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as session:
        await _login(session, url, secret, name)
        async with session.ws_connect(url.replace("http", "ws", 1) + "/ws", heartbeat=None) as ws:
            connected.set()
            while not stop.is_set():
                try:
                    message = await asyncio.wait_for(ws.receive(), 0.5)
                except asyncio.TimeoutError:
                    continue
                if message.type != aiohttp.WSMsgType.TEXT:
                    break
                if message.data.startswith('{"type":"snapshot"'):
                    if counts["measuring"]:
                        counts["snapshots"] += 1


async def _stalled(url: str, secret: str, stop: asyncio.Event, connected: asyncio.Event,
                   state: dict[str, Any]) -> None:
    """Logs in, opens the websocket by hand on a socket with a tiny receive buffer, then never reads again (a frozen
    tab): the kernel's buffers fill within a second or two, and the server must neither queue for it nor wait.
    (aiohttp's client would read on into its own 64 KiB queue first; a raw socket keeps the stall where it is.)"""
    import aiohttp
    from yarl import URL

    from station.auth import COOKIE

    async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as session:
        await _login(session, url, secret, "Stalled")
        cookie = session.cookie_jar.filter_cookies(URL(url))[COOKIE].value
    where = urlsplit(url)
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    # Set before connecting, so the kernel neither grows it nor offers a bigger window.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, STALLED_RCVBUF_BYTES)
    sock.setblocking(False)
    try:
        await loop.sock_connect(sock, (where.hostname, where.port))
        key = base64.b64encode(os.urandom(16)).decode()
        await loop.sock_sendall(sock, (f"GET /ws HTTP/1.1\r\nHost: {where.netloc}\r\nUpgrade: websocket\r\n"
                                       f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                                       f"Sec-WebSocket-Version: 13\r\nCookie: {COOKIE}={cookie}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            byte = await loop.sock_recv(sock, 1)
            if not byte:
                raise RuntimeError("the station closed the stalled client's handshake")
            head += byte
        if not head.startswith(b"HTTP/1.1 101"):
            raise RuntimeError(f"the station refused the stalled client's websocket: {head[:80]!r}")
        connected.set()
        await stop.wait()
        state["closed_by_server"] = await _was_dropped(loop, sock)
    finally:
        sock.close()


async def _was_dropped(loop: asyncio.AbstractEventLoop, sock: socket.socket) -> bool:
    """Whether the server ended the connection (reset or closed): read what is buffered until it says so."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            data = await asyncio.wait_for(loop.sock_recv(sock, 65536), 1.0)
        except (asyncio.TimeoutError, TimeoutError):
            return False                     # still open, nothing more coming: not dropped
        except OSError:                      # ConnectionResetError: the server aborted it
            return True
        if not data:
            return True
    return False


async def _round_with_clients(process: Any, url: str, secret: str, measure_s: float, bar: Any) -> dict[str, Any]:
    stop = asyncio.Event()
    counts = [{"snapshots": 0, "measuring": False} for _ in range(READERS)]
    connected = [asyncio.Event() for _ in range(READERS + 1)]
    stalled_state: dict[str, Any] = {}
    tasks = [asyncio.create_task(_reader(url, secret, f"Reader {i + 1}", counts[i], stop, connected[i]))
             for i in range(READERS)]
    tasks.append(asyncio.create_task(_stalled(url, secret, stop, connected[-1], stalled_state)))
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not all(e.is_set() for e in connected):
        failed = [t for t in tasks if t.done()]
        if failed:
            stop.set()
            raise RuntimeError(f"a station client ended before connecting: {failed[0].exception()!r}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the station's clients did not all connect within {STARTUP_TIMEOUT_S:.0f} s")
        await asyncio.sleep(0.05)
    for c in counts:
        c["measuring"] = True
    started = time.monotonic()
    process.stdin.write(b"go\n")
    await process.stdin.drain()
    await _wait_line(process, "done", measure_s + STARTUP_TIMEOUT_S, bar)
    took_s = time.monotonic() - started
    for c in counts:
        c["measuring"] = False
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    return {"updates_per_s": [round(c["snapshots"] / took_s, 1) for c in counts], "stalled_client": stalled_state}


async def _wait_line(process: Any, word: str, timeout_s: float, bar: Any = None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = await asyncio.wait_for(process.stdout.readline(), max(1.0, deadline - time.monotonic()))
        if not line:
            raise RuntimeError(f"the game's process ended before saying {word!r}")
        if line.decode().strip() == word:
            return
    raise RuntimeError(f"the game did not say {word!r} within {timeout_s:.0f} s")


async def _stderr_lines(process: Any, lines: list[str]) -> None:
    while True:
        line = await process.stderr.readline()
        if not line:
            return
        lines.append(line.decode(errors="replace").rstrip())


async def _one_round(station: bool, measure_s: float, bar: Any, clients: bool = True) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="magupta-bench-station-") as tmp:
        out = Path(tmp) / "round.json"
        args = [sys.executable, "-m", "bench.station", "child", str(out), "--measure-s", str(measure_s)]
        if station:
            args.append("--station")
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(ROOT))
        process = await asyncio.create_subprocess_exec(*args, cwd=ROOT, env=env, stdin=asyncio.subprocess.PIPE,
                                                       stdout=asyncio.subprocess.PIPE,
                                                       stderr=asyncio.subprocess.PIPE)
        lines: list[str] = []
        reading = asyncio.create_task(_stderr_lines(process, lines))
        try:
            await _wait_line(process, "ready", STARTUP_TIMEOUT_S)
            seen: dict[str, Any] = {}
            if station and clients:
                url = _said(lines, r"station: (https?://\S+)")
                secret = _said(lines, r"login secret \(shown this once, stored hashed\): (\S+)")
                seen = await _round_with_clients(process, url, secret, measure_s, bar)
            else:
                process.stdin.write(b"go\n")
                await process.stdin.drain()
                await _wait_line(process, "done", measure_s + STARTUP_TIMEOUT_S)
            await asyncio.wait_for(process.wait(), STARTUP_TIMEOUT_S)
        except BaseException:
            if process.returncode is None:
                process.kill()
                await process.wait()
            raise
        finally:
            await asyncio.wait_for(reading, 30)
        if process.returncode != 0 or not out.exists():
            raise RuntimeError(f"the game's round failed ({process.returncode}):\n" + "\n".join(lines[-20:]))
        return {**json.loads(out.read_text()), **seen}


def _said(lines: list[str], pattern: str) -> str:
    for line in lines:
        found = re.search(pattern, line)
        if found:
            return found.group(1)
    raise RuntimeError(f"the game did not print {pattern!r}:\n" + "\n".join(lines[-20:]))


# --- the figures -------------------------------------------------------------------------------------------------
def _figures(logic: list[float]) -> dict[str, Any]:
    values = np.asarray(logic, dtype=float)
    if values.size == 0:
        return {"frames": 0, "median_ms": None, "p99_ms": None}
    return {"frames": int(values.size), "median_ms": round(float(np.median(values)), 4),
            "p99_ms": round(float(np.percentile(values, 99)), 4)}


def _queues(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """The server's per-client queues over every sample of every station round."""
    control, slots, clients_seen, stalled = 0, 0, 0, 0
    for result in rounds:
        for sample in result.get("server_samples", []):
            clients_seen = max(clients_seen, len(sample["clients"]))
            stalled = max(stalled, sample["stalled"])
            for client in sample["clients"]:
                control = max(control, client["queued_control"])
                slots = max(slots, int(client["slot_full"]))
    return {"max_queued_control_messages": control, "max_snapshots_waiting_per_client": slots,
            "max_clients_connected": clients_seen, "stalled_clients_dropped": stalled}


def _stalled_seen(result: dict[str, Any]) -> dict[str, Any]:
    """What the server did with the client that stopped reading: snapshots it sent before the socket filled, those
    it replaced unsent (latest only: nothing piles up), the most it ever held for it (its slot: at most 1), and
    whether, and how long after connecting, it dropped the client as stalled (a send blocked for the send timeout).
    The server's record of the drop gives the final counts even when the drop came before the first sample."""
    samples = result.get("server_samples", [])
    mine = [next((c for c in s["clients"] if c["name"] == "Stalled"), None) for s in samples]
    seen = [c for c in mine if c is not None]
    readers = [c["sent"] for c in (samples[-1]["clients"] if samples else []) if c["name"] != "Stalled"]
    server = result.get("server") or {}
    drop = next((d for d in server.get("dropped", []) if d.get("name") == "Stalled"), None)
    last = drop or (seen[-1] if seen else None)
    first_gone = next((s["t_s"] for s, c in zip(samples, mine, strict=True) if c is None and s["stalled"] > 0), None)
    return {"sent": last["sent"] if last else None, "skipped": last["skipped"] if last else None,
            "readers_sent_median": float(np.median(readers)) if readers else None,
            "max_snapshots_waiting": max((int(c["slot_full"]) for c in seen), default=0),
            "dropped_as_stalled": drop is not None or (bool(samples) and samples[-1]["stalled"] > 0
                                                       and mine[-1] is None),
            "connected_s_before_drop": drop["connected_s"] if drop else None,
            "gone_by_sample_t_s": first_gone,
            "send_timeout_s": server.get("send_timeout_s"),
            "server_send_buffer_bytes": server.get("send_buffer_bytes"),
            "client_receive_buffer_bytes": STALLED_RCVBUF_BYTES,
            "client_saw_close": result.get("stalled_client", {}).get("closed_by_server")}


def run(measure_s: float = MEASURE_S, rounds: int = ROUNDS) -> dict[str, Any]:
    """Baseline and station rounds, alternating; the JSON described in the module docstring."""
    from station.server import MAX_CONTROL_MESSAGES

    results: dict[str, list[dict[str, Any]]] = {kind: [] for kind in KINDS}
    plan = [kind for _ in range(rounds) for kind in KINDS]
    with tqdm(plan, desc="station", file=sys.stderr, unit="round") as bar:
        for kind in bar:
            bar.set_postfix_str(kind)
            results[kind].append(asyncio.run(_one_round(kind != "baseline", measure_s, bar,
                                                        clients=kind == "station")))
    baseline = _figures([v for r in results["baseline"] for v in r["logic_ms"]])
    idle = _figures([v for r in results["station_no_clients"] for v in r["logic_ms"]])
    station = _figures([v for r in results["station"] for v in r["logic_ms"]])
    difference = None
    if baseline["median_ms"] is not None and station["median_ms"] is not None:
        difference = round(station["median_ms"] - baseline["median_ms"], 4)
    updates = [u for r in results["station"] for u in r["updates_per_s"]]
    queues = _queues(results["station"])
    link = [r.get("link", {}) for r in results["station"]]
    stalled = [_stalled_seen(r) for r in results["station"]]
    return {
        "goal_median_difference_ms": GOAL_MEDIAN_MS,
        "measure_s_per_round": measure_s, "rounds_each": rounds, "readers": READERS, "stalled_readers": 1,
        "baseline": baseline,
        "station": station,
        "station_no_clients": idle,       # the link's snapshots alone: the server serves nobody
        "median_difference_ms": difference,
        "p99_difference_ms": (round(station["p99_ms"] - baseline["p99_ms"], 4)
                              if station["p99_ms"] is not None and baseline["p99_ms"] is not None else None),
        "meets_goal": difference is not None and difference <= GOAL_MEDIAN_MS,
        "per_round_median_ms": {kind: [_figures(r["logic_ms"])["median_ms"] for r in rs]
                                for kind, rs in results.items()},
        "frames_per_s": {kind: [round(r["frames"] / r["wall_s"], 1) for r in rs] for kind, rs in results.items()},
        "updates_per_s_per_reader": {"min": min(updates) if updates else None,
                                     "median": float(np.median(updates)) if updates else None,
                                     "max": max(updates) if updates else None, "all": updates},
        "server_queues": {**queues, "control_queue_bound": MAX_CONTROL_MESSAGES, "snapshot_slot_bound": 1,
                          "bounded": queues["max_queued_control_messages"] <= MAX_CONTROL_MESSAGES
                          and queues["max_snapshots_waiting_per_client"] <= 1},
        "stalled_client": stalled,
        "stalled_client_dropped_every_round": bool(stalled) and all(x["dropped_as_stalled"] for x in stalled),
        "snapshot_build_ms": {"mean": [x.get("build_ms_mean") for x in link],
                              "max": [x.get("build_ms_max") for x in link]},
        "server": [r.get("server") for r in results["station"]],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.station", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command")
    one = sub.add_parser("child", help="one round's game (the benchmark starts it)")
    one.add_argument("out", type=Path)
    one.add_argument("--station", action="store_true")
    one.add_argument("--measure-s", type=float, default=MEASURE_S)
    parser.add_argument("--measure-s", type=float, default=MEASURE_S, help="measured seconds per round")
    parser.add_argument("--rounds", type=int, default=ROUNDS, help="rounds of each, baseline and station")
    args = parser.parse_args(argv)
    if args.command == "child":
        child(args.out, args.station, args.measure_s)
        return 0
    print(json.dumps(run(args.measure_s, args.rounds), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
