"""bHaptics through a twin of its Player (a websocket server on 127.0.0.1) and the 3RD Space vest through a twin
HID bus."""
import time

import pytest

from haptics import HapticOutput, OutputConfigError, TactorCommand
from haptics.devices.bhaptics import HOLD_MS, BHapticsPlayer
from haptics.devices.bhaptics_twin import PlayerTwin
from haptics.devices.thirdspace_twin import VestTwinBus, twin_tables
from haptics.devices.thirdspace_vest import ThirdSpaceVest, load_tables, unconfirmed_vest_report
from haptics.rig_output import output_from_config
from tests.haptics.helpers import wait_for


def test_pulses_reach_the_player_twin_within_its_rate(tmp_path):
    out = output_from_config([{"type": "bhaptics", "name": "vest", "twin": True}], "t.yaml",
                                   run_folder=tmp_path)
    with out:
        player = out.device("vest").player_twin
        for k in range(10):                                   # ten changes in quick succession on VestFront
            # a minute each: on a slow machine the first must still be on when the tenth arrives
            out.submit([TactorCommand("vest", k, 0.5, 60_000.0, "test")])
            time.sleep(0.01)
        assert wait_for(lambda: player.levels("VestFront")[:10] == [0.5] * 10)
        out.submit([TactorCommand("vest", 25, 1.0, 60_000.0, "test")])
        assert wait_for(lambda: player.levels("VestBack")[5] == 1.0)
        # (the 100 ms per position is checked on a stepped clock below: arrival times on a busy machine are not)
        assert wait_for(lambda: out.device("vest").active_keys != [])   # the Player's replies are read
        out.all_off("test over")
        assert wait_for(lambda: player.levels("VestFront") == [0.0] * 20 and player.levels("VestBack") == [0.0] * 20)
    frames = [item["Frame"] for _, doc in player.received for item in doc.get("Submit", [])]
    assert frames and max(f["durationMillis"] for f in frames) <= HOLD_MS    # a dead host's dots stop by themselves


def test_one_submission_per_position_every_100_ms_on_a_stepped_clock():
    clock = [100.0]
    with PlayerTwin(clock=lambda: clock[0]) as player:        # the twin judges the rate on the same clock
        vest = BHapticsPlayer("vest", 40, config={"url": player.url}, clock=lambda: clock[0])
        vest.open()

        def at(ms, levels=None):
            clock[0] = 100.0 + ms / 1000.0
            if levels is not None:
                vest.send(levels)
            vest.tick(clock[0])
            assert wait_for(lambda: len(player.received) == vest.submissions)   # recorded before the clock moves

        for ms in range(10, 110, 10):                         # a change every 10 ms on VestFront
            at(ms, {k: 0.5 for k in range(ms // 10)})
        times = [t for t, doc in player.received]
        assert times == [100.01]                              # the first at once, the other nine wait their turn
        at(110)
        assert player.levels("VestFront")[:10] == [0.5] * 10  # the latest state, 100 ms after the first
        at(115, {k: 0.5 for k in range(10)} | {25: 1.0})     # VestBack's first: at once; VestFront unchanged
        assert player.levels("VestBack")[5] == 1.0
        for ms in range(120, 600, 5):                         # dots on: each position refreshed every 100 ms
            at(ms)
        assert player.too_fast == 0 and player.levels("VestFront")[:10] == [0.5] * 10
        front = [t for t, doc in player.received if doc["Submit"][0]["Frame"]["position"] == "VestFront"]
        assert all(b - a >= 0.1 - 1e-6 for a, b in zip(front, front[1:], strict=False)) and len(front) >= 5
        vest.all_off()                                        # stopping does not wait its turn
        at(600)
        assert player.levels("VestFront") == [0.0] * 20 and player.levels("VestBack") == [0.0] * 20
        frames = [item["Frame"] for _, doc in player.received for item in doc["Submit"]]
        assert all(type(f["durationMillis"]) is int for f in frames)          # the Player's field is an integer
        assert all(type(d["intensity"]) is int and 0 <= d["intensity"] <= 100 for f in frames for d in f["dotPoints"])
        vest.close()


def test_only_loopback_unless_allowed():
    with pytest.raises(OutputConfigError, match="not on this machine"):
        output_from_config([{"type": "bhaptics", "url": "ws://10.1.2.3:15881/v2/feedbacks"}], "rigs/r.yaml")
    with pytest.raises(OutputConfigError, match="positions"):
        output_from_config([{"type": "bhaptics", "positions": ["Tail"]}], "rigs/r.yaml")
    arm = BHapticsPlayer("arm", 0, config={"positions": ["ForearmR"]})
    assert arm.tactor_count == 6


def test_a_player_that_goes_away_is_lost_and_found_again(tmp_path):
    with PlayerTwin() as player:
        out = output_from_config([{"type": "bhaptics", "name": "vest", "url": player.url}], "t.yaml",
                                       run_folder=tmp_path, process=False)
        out.start()
        assert out.stats()["lost"] == []
    # the Player closed: the next send fails, the device is lost and retried
    out.submit([TactorCommand("vest", 1, 0.5, 1000.0, "test")])
    assert wait_for(lambda: out.stats()["lost"] == ["vest"])
    assert "the Player went away" in out.stats()["devices"]["vest"]["error"]
    assert wait_for(lambda: "no bHaptics Player" in out.stats()["devices"]["vest"]["error"])   # retried, refused
    assert out.stats()["lost"] == ["vest"] and out.stats()["reopen_attempts"]["vest"] >= 1
    with PlayerTwin() as again:                          # the Player is back (on another port: point the device there)
        out.device("vest").config["url"] = again.url
        assert wait_for(lambda: out.stats()["lost"] == [])
        out.submit([TactorCommand("vest", 2, 0.5, 1000.0, "test")])
        assert wait_for(lambda: again.levels("VestFront")[2] == 0.5)
        out.close()


def test_the_vest_puffs_cells_through_the_unconfirmed_layout(tmp_path):
    out = output_from_config([{"type": "thirdspace_vest", "name": "vest", "twin": True}], "t.yaml",
                                   run_folder=tmp_path)
    with out:
        vest = out.device("vest")
        out.submit([TactorCommand("vest", 5, 1.0, 200.0, "cue"), TactorCommand("vest", 0, 0.2, 200.0, "cue")])
        assert wait_for(lambda: len(vest.hid.vest.commands) == 2)
        assert sorted(vest.hid.vest.commands) == [(0, 2), (5, 10)]


def test_the_two_plaintext_orders_differ_and_the_tables_come_from_the_header(tmp_path):
    tables = twin_tables()
    a = unconfirmed_vest_report(1, 10, tables)
    b = unconfirmed_vest_report(1, 10, tables, layout="sdk_notes")
    assert len(a) == 11 and a[:3] == b"\x00\x02\x1d" and a != b
    header = tmp_path / "thirdspacevest.h"
    header.write_text("static const uint8_t THIRDSPACEVEST_CACHE_KEY_TABLE[364] = {"
                      + ", ".join(f"0x{v:02x}" for v in tables.key_table) + "};\n"
                      "static const uint8_t THIRDSPACEVEST_CRC8_TABLE[16] = {"
                      + ", ".join(str(v) for v in tables.nibble_table) + "};\n")
    assert load_tables(header).key_table == tables.key_table
    (tmp_path / "bad.h").write_text("nothing here")
    with pytest.raises(ValueError, match="bad.h: no array CACHE_KEY_TABLE"):
        load_tables(tmp_path / "bad.h")


def test_without_tables_the_vest_says_so(tmp_path):
    vest = ThirdSpaceVest("vest", 8, config={}, hid=VestTwinBus())
    out = HapticOutput([vest], run_folder=tmp_path)
    out.start(thread=False)
    assert out.stats()["lost"] == ["vest"] and "key tables absent" in vest.last_error
    out.close()
    assert "key tables absent" in ThirdSpaceVest.probe()


def test_the_tables_from_the_environment(tmp_path, monkeypatch):
    tables = twin_tables()
    header = tmp_path / "thirdspacevest.h"
    header.write_text("uint8_t THIRDSPACEVEST_CACHE_KEY_TABLE[] = {" + ",".join(map(str, tables.key_table))
                      + "};\nuint8_t THIRDSPACEVEST_CRC8_TABLE[] = {" + ",".join(map(str, tables.nibble_table)) + "};")
    monkeypatch.setenv("MAGUPTA_THIRDSPACEVEST_H", str(header))
    assert f"key tables from {header}" in ThirdSpaceVest.probe()
    bus = VestTwinBus(tables)
    vest = ThirdSpaceVest("vest", 8, config={}, hid=bus)      # not a twin: the tables come from the header
    vest.open()
    vest.send({3: 0.9})
    assert bus.vest.commands == [(3, 9)] and vest.tables.source == str(header)
