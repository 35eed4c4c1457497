"""The whole game, headless, in the tour every test here shares: a scripted patient plays every scene on the
default rig; screenshots are real and distinct; the session's data is written."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from panda3d.core import PNMImage

pytestmark = [pytest.mark.autoplay, pytest.mark.xdist_group("full_autoplay")]

SCENES = ["ship", "island", "minigame_lantern_lift", "minigame_temple_of_magupta", "minigame_face_of_cronos",
          "minigame_three_wind_gods", "results", "inventory", "configure", "progress"]


def load_png(path: Path) -> np.ndarray:
    image = PNMImage()
    assert image.read(str(path)), path
    w, h = image.getXSize(), image.getYSize()
    step = 8   # a sampled grid is plenty to tell pictures apart
    return np.array([[image.getXel(x, y) for x in range(0, w, step)] for y in range(0, h, step)])


@pytest.fixture
def autoplay(full_autoplay):
    return full_autoplay.result, full_autoplay.shots, full_autoplay.data


def test_autoplay_exits_cleanly(autoplay):
    result, _, _ = autoplay
    assert result.returncode == 0, result.stderr[-3000:]


def test_every_scene_has_a_screenshot(autoplay):
    _, shots, _ = autoplay
    names = [p.name for p in shots.glob("*.png")]
    for scene in SCENES:
        assert any(n.startswith(scene + "-") for n in names), (scene, names)
    for tag in ("start", "mid", "end"):
        assert any(n.startswith(f"minigame_lantern_lift-{tag}-") for n in names), tag


def test_screenshots_are_not_blank_and_differ_from_each_other(autoplay):
    _, shots, _ = autoplay
    images = {p.name: load_png(p) for p in sorted(shots.glob("*.png"))}
    for name, pixels in images.items():
        assert pixels.std() > 0.05, f"{name} is (nearly) one colour"
    per_scene = {}
    for name, pixels in images.items():
        per_scene.setdefault(name.split("-")[0], pixels)
    scenes = list(per_scene)
    for i, a in enumerate(scenes):
        for b in scenes[i + 1:]:
            difference = np.abs(per_scene[a] - per_scene[b]).mean()
            assert difference > 0.03, f"{a} and {b} look the same ({difference:.3f})"


def test_session_data_is_written(autoplay):
    _, _, data = autoplay
    patient = data / "patients" / "demo"
    profile = yaml.safe_load((patient / "profile.yaml").read_text())
    assert profile["schema"] == 2 and profile["inventory"]["counts"]
    assert profile["last_results"].keys() >= {"lantern_lift", "temple_of_magupta"}
    assert any(h["what"].startswith("baseline.") for h in profile["history"])   # the autopilot beat a baseline
    sessions = list((patient / "sessions").iterdir())
    assert len(sessions) == 1
    summary = json.loads((sessions[0] / "summary.json").read_text())
    assert summary["points"] > 0
    events = [json.loads(line) for line in (sessions[0] / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    for kind in ("scene", "minigame_start", "artifact", "movement", "minigame_end", "screenshot"):
        assert kind in kinds, kind
    assert "stopped" not in kinds, "the scripted run was stopped by --seconds (game time)"
    assert "stalled" not in kinds, [e for e in events if e["kind"] == "stalled"]
    for name in ("signals.csv", "input.mgrec", "pois.c3d", "movements_reach.csv", "movements_walking.csv",
                 "movements_head_movement.csv"):
        assert (sessions[0] / name).stat().st_size > 0, name
    scenes = [e["scene"] for e in events if e["kind"] == "scene"]
    assert scenes[:4] == ["Ship", "Island", "MiniGame", "Results"]
    assert "Inventory" in scenes and "Configure" in scenes


def test_the_games_report_the_studys_measures(autoplay):
    """The autopilot walks at 4.2 km/h, reaches to about 2 m and swings the head through arcs of 110 (nod),
    150 (turn) and 70 deg (tilt), as the simulated tracker sees it; each game reports the study's measures."""
    _, _, data = autoplay
    [session] = list((data / "patients" / "demo" / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    ends = {e["game"]: e["measures"] for e in events if e["kind"] == "minigame_end" and not e["aborted"]}
    assert ends["temple_of_magupta"]["mean_speed_kmh"] == pytest.approx(4.2, abs=0.4)
    cronos = ends["face_of_cronos"]
    assert cronos["reaches_left"] + cronos["reaches_right"] == cronos["reaches"] and cronos["reaches_left"] >= 2
    for arm in ("left", "right"):
        mean, best = cronos[f"mean_reach_{arm}_m"], cronos[f"best_{arm}_m"]
        assert 1.7 < mean <= best + 1e-9, (arm, mean, best)
        assert 0.3 < cronos[f"mean_reach_{arm}_above_shoulder_m"] < 0.9      # the shoulder known from the tracker
    winds = ends["three_wind_gods"]
    assert not [k for k in winds if k.startswith("best_")]                      # no one-sided figures any more
    arcs = {"flexion": 110.0, "rotation": 150.0, "lateral": 70.0}
    played = [axis for axis in arcs if winds[f"movements_{axis}"]]
    assert played and winds["notes_played"] >= 3
    for axis in played:
        assert winds[f"mean_{axis}_arc_deg"] == pytest.approx(arcs[axis], abs=8), axis
    with (session / "movements_head_movement.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and all(r["through_neutral"] == "True" and float(r["arc_deg"]) >= float(r["required_arc_deg"])
                        for r in rows if r["reached_range"] == "True")
    assert all(float(r["from_deg"]) * float(r["to_deg"]) < 0 for r in rows if r["through_neutral"] == "True")


# --- haptic feedback: the default rig wears the simulated sleeve ----------------------------------------------------
GAMES = [scene.removeprefix("minigame_") for scene in SCENES if scene.startswith("minigame_")]


def game_windows(events: list[dict]) -> dict[str, tuple[float, float]]:
    """Each game's first run, from its start to its end, on the session's clock."""
    windows: dict[str, tuple[float, float]] = {}
    started: dict[str, float] = {}
    for e in events:
        if e["kind"] == "minigame_start":
            started.setdefault(e["game"], e["t_s"])
        elif e["kind"] == "minigame_end" and e["game"] in started and e["game"] not in windows:
            windows[e["game"]] = (started[e["game"]], e["t_s"])
    return windows


def test_every_game_plays_with_the_simulated_sleeve_and_haptics_csv_holds_its_commands(autoplay):
    _, _, data = autoplay
    [session] = list((data / "patients" / "demo" / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    with (session / "haptics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0]) == ["time_s", "device", "tactor", "intensity", "duration_ms", "mode"]
    assert {r["device"] for r in rows} == {"sleeve"}
    # (0: a pulse the device's duty-cycle limit held off; the skin got nothing, and the row says so)
    assert all(0 <= int(r["tactor"]) < 12 and 0 <= float(r["intensity"]) <= 1 and float(r["duration_ms"]) > 0
               for r in rows)
    assert sum(float(r["intensity"]) > 0 for r in rows) > len(rows) / 2
    times = [float(r["time_s"]) for r in rows]
    assert times == sorted(times)
    modes = {r["mode"] for r in rows}
    assert modes >= {"cue", "guidance", "saltation", "augmentation"}, modes
    windows = game_windows(events)
    for game in GAMES:
        start, end = windows[game]
        during = [r for r in rows if start <= float(r["time_s"]) <= end + 0.5]
        assert during, f"{game}: no haptic command between {start} and {end} s"
    def modes_in(game: str) -> set[str]:
        start, end = windows[game]
        return {r["mode"] for r in rows if start <= float(r["time_s"]) <= end}

    assert "guidance" in modes_in("face_of_cronos") and "saltation" in modes_in("three_wind_gods")
    assert "augmentation" in modes_in("temple_of_magupta")       # a falling stone met the body (collision)
    offs = {e.get("reason") for e in events if e["kind"] == "haptics_off"}
    assert offs & {"game finished", "scene end"} and "exit" in offs


def test_the_games_screenshots_show_the_tactors(autoplay):
    """In each game's screenshots the tactors' figure sits where the game put it: its dark panel, the body's white
    outline and the twelve squares (grey at rest, amber while or just after they vibrate)."""
    from game.discovery import BUILTIN_DIR, discover
    from game.haptics_hud import HALF_H, HALF_W, HapticsHud
    _, shots, _ = autoplay
    classes = discover([BUILTIN_DIR]).games
    for game in GAMES:
        x, y = classes[game].cls.haptics_hud_pos or HapticsHud.DEFAULT_POS
        for path in sorted(shots.glob(f"minigame_{game}-*.png"))[:2]:      # the start and the middle
            image = PNMImage()
            assert image.read(str(path)), path
            w, h = image.getXSize(), image.getYSize()
            columns = [int(((x + k * HALF_W * 0.9) / (w / h) + 1) / 2 * w) for k in (-1, 1)]
            rows = [int((1 - (y + k * HALF_H * 0.85)) / 2 * h) for k in (1, -1)]
            outline = squares = 0
            for j in range(*rows):
                for i in range(*columns):
                    r, g, b = image.getXel(i, j)
                    outline += r > 0.75 and g > 0.75 and b > 0.75
                    rest = abs(r - 0.32) < 0.06 and abs(g - 0.34) < 0.06 and abs(b - 0.4) < 0.06
                    lit = r > 0.6 and g > 0.4 and b < 0.35
                    squares += rest or lit
            assert outline > 100, f"{path.name}: no body outline at {x, y} ({outline} white pixels)"
            assert squares > 12 * 20, f"{path.name}: the tactors are not drawn ({squares} pixels)"
