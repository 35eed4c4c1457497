"""A station on loopback over the demo feed, with a clock the tests move forward (no sleeping to expire)."""
from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from profiles.store import ProfileStore
from station.demo import DemoGame
from station.hub import StationHub
from station.server import StationServer


class ShiftedClock:
    """time.monotonic plus an offset a test can advance: sessions and the lock see hours pass in an instant."""

    def __init__(self) -> None:
        self.offset_s = 0.0

    def __call__(self) -> float:
        return time.monotonic() + self.offset_s

    def advance(self, seconds: float) -> None:
        self.offset_s += seconds


@dataclass
class Station:
    server: StationServer
    hub: StationHub
    game: DemoGame
    clock: ShiftedClock
    secret: str
    data_dir: Path
    store: ProfileStore
    patient: str
    logged: list[dict[str, Any]] = field(default_factory=list)

    @property
    def url(self) -> str:
        return self.server.url


def wait_for(condition: Any, timeout_s: float = 30.0, what: str = "condition") -> Any:
    """Poll ``condition`` until it is truthy; a generous timeout only catches a stall."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def station(tmp_path: Path) -> Iterator[Station]:
    yield from make_station(tmp_path)


def make_station(tmp_path: Path, patient: str = "P-0042", **options: Any) -> Iterator[Station]:
    store = ProfileStore(tmp_path)
    profile = store.load_or_create(patient, alias="Sailor")
    logged: list[dict[str, Any]] = []

    def log(what: str, old: Any, new: Any, why: str) -> None:
        loaded = store.load(profile.patient)
        loaded.log(what, old, new, why=why)
        store.save(loaded)
        logged.append({"what": what, "old": old, "new": new, "why": why})

    hub = StationHub()
    game = DemoGame(hub, patient=patient, alias=profile.alias, log=log)
    clock = ShiftedClock()
    settings: dict[str, Any] = {"login_delay_s": 0.0, "clock": clock, **options}
    server = StationServer(hub, data_dir=tmp_path, store=store, patient=patient, **settings)
    game.start()
    server.start()
    assert server.secret_created is not None
    try:
        yield Station(server, hub, game, clock, server.secret_created, tmp_path, store, patient, logged)
    finally:
        server.stop()
        game.stop()
