"""The one append-writer: throttled flushes, syncs on schedule (by the syncer when nothing more is written), writes
that never wait for the disk, nothing lost on close, and the lock that marks a live file."""
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

import durable.appender as appender_module
from durable import SYNCER, Appender, InUseError, Syncer, in_use
from tests.conftest import ROOT

STALL_S = 60.0       # a safety net for a broken build, never what decides a pass


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def wait_until(condition, what: str, stall_s: float = STALL_S):
    """Poll ``condition()`` until it is truthy; fail (naming ``what``) only if it never becomes so."""
    deadline = time.monotonic() + stall_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.01)
    pytest.fail(f"stalled: {what} after {stall_s} s")


@pytest.fixture
def fsyncs(monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(appender_module.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    return synced


def test_writes_reach_the_os_only_after_the_flush_interval(tmp_path):
    clock = FakeClock()
    path = tmp_path / "rows.csv"
    out = Appender(path, flush_every_s=0.2, clock=clock, syncer=Syncer(auto_start=False))
    out.write("a\n")
    assert path.read_text() == ""            # buffered: not yet handed to the OS
    clock.now_s = 0.25
    out.write("b\n")
    assert path.read_text() == "a\nb\n"
    out.close()


def test_without_a_syncer_thread_the_writer_syncs_on_its_own_interval(tmp_path, fsyncs):
    clock = FakeClock()
    out = Appender(tmp_path / "x.bin", binary=True, flush_every_s=0.0, sync_every_s=1.0, clock=clock,
                   syncer=Syncer(auto_start=False))
    for step in range(10):
        clock.now_s = step * 0.3
        out.write(b"x")
    assert len(fsyncs) == 2                  # at 1.2 s and 2.4 s
    out.close()
    assert len(fsyncs) == 3 and out.closed
    out.close()                              # a second close does nothing
    assert len(fsyncs) == 3


def test_the_syncer_flushes_and_syncs_a_last_row_that_no_write_follows(tmp_path, fsyncs):
    clock, syncer = FakeClock(), Syncer(tick_s=0.1, auto_start=False)
    path = tmp_path / "signals.csv"
    out = Appender(path, flush_every_s=0.2, sync_every_s=1.0, clock=clock, syncer=syncer)
    clock.now_s = 0.5
    out.write("first\n")                     # 0.5 s after the last flush: handed to the OS at once
    out.write("last\n")                      # and this one waits in Python's buffer; nothing follows it
    assert path.read_text() == "first\n"
    deadlines = {}
    for tick in range(1, 16):
        clock.now_s = 0.5 + tick * 0.1
        syncer.tick()
        if "os" not in deadlines and path.read_text() == "first\nlast\n":
            deadlines["os"] = clock.now_s - 0.5
        if "disk" not in deadlines and fsyncs:
            deadlines["disk"] = clock.now_s - 0.5
    assert deadlines["os"] <= 0.2 + 1e-9 and deadlines["disk"] <= 1.0 + 1e-9
    assert len(fsyncs) == 1                  # nothing new since: no more syncs
    out.close()


def test_a_write_never_waits_for_a_slow_disk(tmp_path, monkeypatch):
    entered, release = threading.Event(), threading.Event()

    def slow_fsync(fd):
        entered.set()
        release.wait(STALL_S)                # the disk takes its time

    monkeypatch.setattr(appender_module.os, "fsync", slow_fsync)
    out = Appender(tmp_path / "rows.csv", flush_every_s=0.0, syncer=Syncer(auto_start=False))
    out.write("a\n")
    syncing = threading.Thread(target=out.sync)
    syncing.start()
    assert entered.wait(STALL_S)
    writing = threading.Thread(target=lambda: [out.write(f"{i}\n") for i in range(100)])
    writing.start()
    writing.join(STALL_S)
    still_syncing = syncing.is_alive()
    release.set()
    syncing.join(STALL_S)
    assert not writing.is_alive() and still_syncing      # the writes finished while the fsync was still waiting
    out.close()
    assert (tmp_path / "rows.csv").read_text().splitlines() == ["a"] + [str(i) for i in range(100)]


def test_writers_on_two_threads_and_the_syncer_thread_keep_every_line_whole(tmp_path):
    path = tmp_path / "input.jsonl"
    out = Appender(path, flush_every_s=0.0005)     # the process's syncer thread flushes too
    assert SYNCER.running

    def writer(name):
        for i in range(5000):
            out.write(f"{name},{i},{'x' * (i % 50)}\n")

    threads = [threading.Thread(target=writer, args=(name,)) for name in ("frame", "input")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    out.close()
    lines = path.read_text().splitlines()
    for name in ("frame", "input"):
        mine = [line.split(",") for line in lines if line.startswith(name + ",")]
        assert [int(cells[1]) for cells in mine] == list(range(5000))
        assert all(cells[2] == "x" * (int(cells[1]) % 50) for cells in mine)
    assert len(lines) == 10000


def test_a_stuck_writer_still_gets_its_last_row_to_the_os(tmp_path):
    """The frame loop writes a row and then hangs: the syncer thread hands the row to the OS anyway, so a kill
    keeps it. Without the syncer the row would wait in Python's buffer for a write that never comes."""
    path = tmp_path / "signals.csv"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from durable import Appender
        out = Appender({str(path)!r}, flush_every_s=0.2)
        out.write("time_s\\n")                   # within 0.2 s of opening: both rows wait in Python's buffer
        out.write("12.5\\n")
        print("written", flush=True)
        time.sleep(3600)                        # stuck: no write will ever follow
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline().strip() == "written"
        wait_until(lambda: path.read_text() == "time_s\n12.5\n", "the last row reaching the OS")
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.wait()
    assert path.read_text() == "time_s\n12.5\n"


def test_close_keeps_everything_and_reopening_appends(tmp_path):
    path = tmp_path / "events.jsonl"
    first = Appender(path)
    first.write("one\n")
    first.close()
    second = Appender(path)
    second.write("two\n")
    second.close()
    assert path.read_text() == "one\ntwo\n"
    assert (path.stat().st_mode & 0o777) == 0o600
    assert first not in SYNCER.appenders() and second not in SYNCER.appenders()


def test_an_exclusive_file_is_in_use_while_open_and_free_once_its_process_is_killed(tmp_path):
    path = tmp_path / "events.jsonl"
    out = Appender(path, exclusive=True)
    assert in_use(path)
    with pytest.raises(InUseError, match="events.jsonl"):
        Appender(path, exclusive=True)
    out.close()
    assert not in_use(path) and not in_use(tmp_path / "missing.jsonl")

    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from durable import Appender
        out = Appender({str(path)!r}, exclusive=True)
        print("open", flush=True)
        time.sleep(3600)
    """)
    holder = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        assert in_use(path)
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    assert not in_use(path)                  # the kernel let go of the dead process's lock


def test_a_file_system_without_locks_still_gets_its_file_written(tmp_path, monkeypatch, caplog):
    import durable.lock as lock

    def refuse(fd, operation):
        raise OSError(37, "No locks available")

    monkeypatch.setattr(lock.fcntl, "flock", refuse)
    path = tmp_path / "events.jsonl"
    out = Appender(path, exclusive=True, flush_every_s=0.0)
    out.write("one\n")
    assert path.read_text() == "one\n" and not in_use(path)
    assert "cannot lock" in caplog.text and "events.jsonl" in caplog.text
    out.close()
