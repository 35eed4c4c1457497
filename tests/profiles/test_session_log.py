import json
import os
import signal
import subprocess
import sys
import textwrap
import time

from profiles.session_log import SessionLog, read_events
from tests.conftest import ROOT


def test_a_closed_session_has_events_and_a_summary(tmp_path):
    log = SessionLog.open(tmp_path, "demo")
    log.event("scene", scene="Ship")
    log.event("artifact", type="shell", count=1)
    log.close({"points": 1})
    events = read_events(log.folder)
    assert [e["kind"] for e in events] == ["session_start", "scene", "artifact", "session_end"]
    assert all(e["patient"] == "demo" for e in events)
    assert json.loads((log.folder / "summary.json").read_text())["points"] == 1
    assert json.loads((log.folder / "session.json").read_text())["state"] == "closed"


def test_a_torn_last_line_is_skipped(tmp_path):
    log = SessionLog.open(tmp_path, "demo")
    log.event("scene", scene="Ship")
    with open(log.folder / "events.jsonl", "a") as handle:
        handle.write('{"kind": "half')
    assert [e["kind"] for e in read_events(log.folder)] == ["session_start", "scene"]


def test_a_killed_writer_loses_at_most_the_last_second(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from profiles.session_log import SessionLog
        log = SessionLog.open(__import__("pathlib").Path({str(tmp_path)!r}), "demo")
        print(log.folder, flush=True)
        i = 0
        while True:
            log.event("tick", i=i)
            i += 1
            time.sleep(0.01)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    folder = writer.stdout.readline().strip()
    time.sleep(1.5)
    os.kill(writer.pid, signal.SIGKILL)
    writer.wait()
    events = read_events(folder)
    ticks = [e["i"] for e in events if e["kind"] == "tick"]
    assert len(ticks) > 50                              # about 1.5 s at 100 Hz, minus at most a second
    assert ticks == list(range(len(ticks)))             # nothing corrupt, nothing out of order
    meta = json.loads(open(os.path.join(folder, "session.json")).read())
    assert meta["state"] == "open" and not os.path.exists(os.path.join(folder, "summary.json"))
