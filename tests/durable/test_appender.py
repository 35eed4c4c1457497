"""The one append-writer: throttled flushes, syncs on schedule, nothing lost on close."""
from durable import Appender


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_writes_reach_the_os_only_after_the_flush_interval(tmp_path):
    clock = FakeClock()
    path = tmp_path / "rows.csv"
    out = Appender(path, flush_every_s=0.2, clock=clock)
    out.write("a\n")
    assert path.read_text() == ""            # buffered: not yet handed to the OS
    clock.now_s = 0.25
    out.write("b\n")
    assert path.read_text() == "a\nb\n"
    out.close()


def test_sync_follows_its_own_interval(tmp_path, monkeypatch):
    import durable.appender as appender
    synced = []
    monkeypatch.setattr(appender.os, "fsync", lambda fd: synced.append(fd))
    clock = FakeClock()
    out = Appender(tmp_path / "x.bin", binary=True, flush_every_s=0.0, sync_every_s=1.0, clock=clock)
    for step in range(10):
        clock.now_s = step * 0.3
        out.write(b"x")
    assert len(synced) == 2                  # at 1.2 s and 2.4 s
    out.close()
    assert len(synced) == 3 and out.closed
    out.close()                              # a second close does nothing
    assert len(synced) == 3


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
