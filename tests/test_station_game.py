"""The therapist's station end to end: the game as a user starts it (``main.py --headless --station 127.0.0.1:0``,
the default rig, the wall clock) and the station's pages in a real headless Chromium driven by selenium.

One therapist logs in, watches the plots move, takes control, starts a mini-game from the station, pauses and
resumes it, changes a setting (a value out of range is refused, a valid one lands in the patient's profile and its
history with who changed it) and ends the game; a second therapist logs in, watches, and is refused control. Every
wait is on a condition with a generous timeout: nothing here depends on the machine's speed. Screenshots of the
pages are saved in the test's folder (``STATION_SHOTS=DIR`` keeps a copy there, to look at).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from profiles.store import ProfileStore
from tests.conftest import run_game

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
PATIENT = "P-0042"
WAIT_S = 120.0            # a stall guard: the game and the browser share a busy machine



def wait_for(condition, what: str, timeout_s: float = WAIT_S, show=None):
    """Poll ``condition`` until it gives something truthy; only a stall (no progress for ``timeout_s``) fails."""
    deadline = time.monotonic() + timeout_s
    last_error = None
    while time.monotonic() < deadline:
        try:
            value = condition()
        except Exception as exc:          # an element not there yet, a page mid-reload
            last_error, value = exc, None
        if value:
            return value
        time.sleep(0.1)
    seen = f"\nwhat there was: {show()}" if show else ""
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what} (last error: {last_error!r}){seen}")


class Game:
    """``main.py --station`` in its own process (Panda3D allows one ShowBase per process), its stderr read."""

    def __init__(self, data: Path) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        self.process = subprocess.Popen(
            [sys.executable, str(ROOT / "main.py"), "--headless", "--station", "127.0.0.1:0", "--data-dir", str(data),
             "--patient", PATIENT, "--alias", "Sailor", "--seconds", "1800", "--resolution", "640x360"],
            cwd=ROOT, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))

    def said(self, pattern: str) -> str | None:
        for line in self.lines:
            found = re.search(pattern, line)
            if found:
                return found.group(1)
        if self.process.poll() is not None:
            raise AssertionError(f"the game exited ({self.process.returncode}):\n" + "\n".join(self.lines[-30:]))
        return None

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)       # what Ctrl-C does: the session is closed properly
            try:
                self.process.wait(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def chromium(profile_dir: Path):
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip(f"needs Debian's chromium and chromedriver ({CHROMIUM}, {CHROMEDRIVER}); `make test` installs "
                    "them")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", f"--user-data-dir={profile_dir}", "--window-size=1400,1800"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)


def shot(driver, folder: Path, name: str) -> Path:
    path = folder / f"{name}.png"
    driver.save_screenshot(str(path))
    keep = os.environ.get("STATION_SHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(keep) / path.name)
    return path


def text(driver, element_id: str) -> str:
    from selenium.webdriver.common.by import By
    return driver.find_element(By.ID, element_id).text


def log_in(driver, url: str, name: str, secret: str) -> None:
    from selenium.webdriver.common.by import By
    driver.get(url + "/")
    wait_for(lambda: driver.find_element(By.ID, "secret"), "the login page")
    driver.find_element(By.ID, "name").send_keys(name)
    driver.find_element(By.ID, "secret").send_keys(secret)
    driver.find_element(By.ID, "login").click()
    wait_for(lambda: text(driver, "patient-id") == PATIENT, "the live page with the patient's ID")


def paused(driver) -> bool:
    """The banner says the game is paused ("PAUSED · Lantern Lift", or "SENSOR LOST: … · paused" when a busy
    machine makes the simulated sensors late: the mini-game's own rule, which the test does not control)."""
    banner = text(driver, "banner")
    return banner.startswith("PAUSED") or (banner.startswith("SENSOR LOST") and banner.endswith("paused"))


def running(driver) -> bool:
    banner = text(driver, "banner")
    return banner.startswith("Running") or (banner.startswith("SENSOR LOST") and not banner.endswith("paused"))


def signal_reading(driver, name: str) -> str:
    from selenium.webdriver.common.by import By
    card = driver.find_element(By.CSS_SELECTOR, f'.signal[data-signal="{name}"] .signal-value')
    return card.text


def signal_plot(driver, name: str) -> str:
    """The signal's plot as the browser drew it (a PNG data URL): it changes as new samples are drawn."""
    return driver.execute_script(
        "var c = document.querySelector(arguments[0]); return c ? c.toDataURL() : '';",
        f'.signal[data-signal="{name}"] canvas')


def click(driver, element_id: str) -> None:
    from selenium.webdriver.common.by import By
    button = wait_for(lambda: (b := driver.find_element(By.ID, element_id)).is_enabled() and b, f"#{element_id}")
    button.click()


def end_the_game(driver) -> None:
    """Press "End the game" twice: the page sends the end only on a second press within 4 s (a slip of the finger
    must not end a game). A press so late (a busy machine) that the page armed the button again instead is followed
    by one more; the page never sends two ends for one pair."""
    from selenium.webdriver.common.by import By
    click(driver, "end")
    wait_for(lambda: text(driver, "end") == "Press again to end", "the end button to ask for a second press")
    click(driver, "end")

    def ended() -> bool:
        if text(driver, "scene") == "results":
            return True
        if text(driver, "end") == "Press again to end":
            driver.find_element(By.ID, "end").click()
        return False
    wait_for(ended, "the results screen", show=lambda: " | ".join(
        f"{name}: {text(driver, name)!r}" for name in ("scene", "banner", "lock-state", "control-message", "end")))


def send_over_own_socket(driver, message: dict) -> dict:
    """Send ``message`` on a websocket of this browser's own (its session cookie, the page's origin) and return the
    answer to it: what the server does whatever the page's buttons allow."""
    script = """
        const done = arguments[arguments.length - 1];
        const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
        ws.onopen = () => ws.send(JSON.stringify(arguments[0]));
        ws.onmessage = (event) => {
            const m = JSON.parse(event.data);
            if (m.type === "reply" || m.type === "control" || m.type === "error") { ws.close(); done(m); }
        };
        ws.onerror = () => done({type: "socket error"});
    """
    driver.set_script_timeout(WAIT_S)
    return driver.execute_async_script(script, {**message, "ref": "test"})


#: Lantern Lift's longest time limit (s). At its default 120 s of the wall clock a busy machine's slow browser steps
#: outlast the game, which then ends on its own before the station's "end" (the "end" button is never enabled).
LONGEST_LIMIT_S = 900


@pytest.fixture
def game(tmp_path):
    store = ProfileStore(tmp_path / "data")
    profile = store.load_or_create(PATIENT, alias="Sailor")
    profile.minigame_settings["lantern_lift"] = {"time_limit_s": LONGEST_LIMIT_S}
    store.save(profile)
    running = Game(tmp_path / "data")
    yield running
    running.stop()


@pytest.mark.slow
def test_a_therapist_watches_and_steers_a_running_game_and_a_second_one_only_watches(game, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    url = wait_for(lambda: game.said(r"station: (https?://\S+)"), "the game to say the station's address")
    secret = wait_for(lambda: game.said(r"login secret \(shown this once, stored hashed\): (\S+)"),
                      "the game to print the new secret")
    shots = tmp_path / "shots"
    shots.mkdir()
    first = chromium(tmp_path / "chrome-1")
    second = None
    try:
        # A wrong secret is refused on the login page.
        first.get(url + "/")
        wait_for(lambda: first.find_element(By.ID, "secret"), "the login page")
        first.find_element(By.ID, "name").send_keys("Dr Berg")
        first.find_element(By.ID, "secret").send_keys("not-the-secret")
        first.find_element(By.ID, "login").click()
        wait_for(lambda: "Wrong secret" in first.page_source, "the wrong secret to be refused",
                 show=lambda: first.current_url + "\n" + first.page_source)
        shot(first, shots, "01-login-refused")

        log_in(first, url, "Dr Berg", secret)
        assert text(first, "my-name") == "Dr Berg"
        wait_for(lambda: text(first, "scene") == "ship", "the ship scene")
        # The plots move: the wrist height's plot is drawn anew as samples arrive. (Its reading, to the centimetre,
        # may stay the same for minutes while the arm rests: the tracker's noise is a millimetre.)
        wait_for(lambda: signal_reading(first, "reach.left.height_m") not in ("", "-"), "the wrist height's reading")
        before = wait_for(lambda: signal_plot(first, "reach.left.height_m"), "the wrist height's plot")
        wait_for(lambda: signal_plot(first, "reach.left.height_m") not in ("", before), "the plot to update")
        assert first.find_element(By.CSS_SELECTOR, '.signal[data-signal="reach.left.height_m"] canvas')
        shot(first, shots, "02-watching-the-ship")

        # Take control and start a mini-game from the station.
        click(first, "take")
        wait_for(lambda: text(first, "lock-state") == "You have control.", "the lock")
        wait_for(lambda: Select(first.find_element(By.ID, "start-game")).options, "the list of mini-games")
        Select(first.find_element(By.ID, "start-game")).select_by_value("lantern_lift")
        click(first, "start")
        wait_for(lambda: text(first, "minigame-name") == "Lantern Lift", "Lantern Lift to run")
        wait_for(lambda: running(first), "the running banner")
        wait_for(lambda: text(first, "remaining") not in ("", "-"), "the game's timer")
        shot(first, shots, "03-lantern-lift-running")

        # Pause: the game's clock stops; resume: it goes on.
        click(first, "pause")
        wait_for(lambda: paused(first), "the paused banner")
        frozen = text(first, "remaining")
        time.sleep(2.5)               # not a speed assumption: a paused clock must not move in any length of time
        # Still paused (waited for: on a busy machine the banner may say "No data from the game" for a moment),
        # and the clock did not move meanwhile.
        wait_for(lambda: paused(first), "the game to stay paused", show=lambda: text(first, "banner"))
        assert text(first, "remaining") == frozen
        shot(first, shots, "04-paused")
        click(first, "resume")
        wait_for(lambda: running(first), "the game to run again")
        wait_for(lambda: text(first, "remaining") != frozen, "the timer to move again")

        # A setting out of its range is refused with a sentence; a valid one is saved, with who.
        Select(first.find_element(By.ID, "param-game")).select_by_value("lantern_lift")
        field = wait_for(lambda: first.find_element(By.ID, "param-lanterns"), "the Lanterns field")
        wait_for(lambda: field.is_enabled(), "the field to be editable")
        field.clear()
        field.send_keys("55")
        click(first, "param-apply")
        wait_for(lambda: "must lie between 2 and 20 lifts; 55 was not kept" in text(first, "param-message"),
                 "the refusal")
        shot(first, shots, "05-setting-refused")
        field = first.find_element(By.ID, "param-lanterns")
        field.clear()
        field.send_keys("12")
        click(first, "param-apply")
        wait_for(lambda: text(first, "param-message").startswith("Saved for Lantern Lift"), "the setting saved")
        assert "take effect when it starts again" in text(first, "param-message")
        store = ProfileStore(tmp_path / "data")
        profile = wait_for(lambda: (p := store.load(PATIENT)).minigame_settings["lantern_lift"].get("lanterns") and p,
                           "the profile on disk")
        assert profile.minigame_settings["lantern_lift"]["lanterns"] == 12
        entry = profile.history[-1]
        assert entry["what"] == "settings.lantern_lift" and entry["new"]["lanterns"] == 12
        assert entry["why"] == "from the station by Dr Berg"
        shot(first, shots, "06-setting-saved")

        # A second therapist watches: refused control while the first holds it, and refused a command.
        second = chromium(tmp_path / "chrome-2")
        log_in(second, url, "Dr Ames", secret)
        wait_for(lambda: text(second, "lock-state") == "Dr Berg has control; you are watching.", "the watcher's view")
        assert not second.find_element(By.ID, "pause").is_enabled()
        wait_for(lambda: text(second, "minigame-name") == "Lantern Lift", "the watcher to see the game")
        refused = send_over_own_socket(second, {"type": "take_control"})
        assert refused["type"] == "control" and not refused["ok"] and "Dr Berg" in refused["message"]
        refused = send_over_own_socket(second, {"type": "pause"})
        assert refused["type"] == "reply" and not refused["ok"], refused
        # The game was not paused by the watcher: it runs on (a pause would never lift: only Dr Berg could resume
        # it). Waited for, not looked at once: a busy machine's late sensors pause it for a moment on their own.
        # The session's events below show no action by the watcher at all.
        wait_for(lambda: running(first), "the game to run on", show=lambda: text(first, "banner"))
        shot(second, shots, "07-second-station-watching")

        # End the game from the station (two presses, so a slip of the finger does not end it).
        end_the_game(first)
        assert text(first, "minigame-name") == "none"
        shot(first, shots, "08-ended")
    finally:
        first.quit()
        if second is not None:
            second.quit()

    assert game.stop() == 0
    session = next((tmp_path / "data" / "patients" / PATIENT / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    actions = [(e.get("action"), e.get("by")) for e in events if e.get("kind") == "station"]
    assert actions == [("start_minigame", "Dr Berg"), ("pause", "Dr Berg"), ("resume", "Dr Berg"),
                       ("end", "Dr Berg")]
    assert any(e.get("kind") == "configuration" and e.get("by") == "Dr Berg" for e in events)


@pytest.mark.parametrize("args, said", [
    (["--station", "localhost"], "argument --station: 'localhost' is not HOST:PORT"),
    (["--station", "127.0.0.1:70000"], "argument --station: port 70000 is out of range 0..65535"),
    (["--station-cert", "c.pem", "--station-key", "k.pem"], "--station-cert and --station-key go with --station"),
    (["--station", "0.0.0.0:0", "--station-cert", "c.pem"], "--station-cert and --station-key go together"),
])
def test_a_bad_station_option_is_a_clear_error_before_the_game_starts(args, said, tmp_path):
    result = run_game("--headless", "--data-dir", str(tmp_path), *args, timeout_s=120)
    assert result.returncode == 2 and said in result.stderr, result.stderr


def test_off_loopback_the_station_is_served_over_tls_with_its_fingerprint_said(tmp_path, capsys, monkeypatch):
    from game.app import AppOptions
    from host.build import StationError, build_station
    from station.hub import StationHub
    # Tests talk only to loopback: the station is told its address is reachable from the network (what decides
    # TLS) while it still binds 127.0.0.1.
    monkeypatch.setattr("station.tls.is_loopback", lambda host: False)
    server = build_station(AppOptions(station="127.0.0.1:0", data_dir=tmp_path, patient=PATIENT), StationHub())
    try:
        said = capsys.readouterr().err
        assert server.url.startswith("https://")
        assert re.search(r"SHA-256 fingerprint: ([0-9A-F]{2}:){31}[0-9A-F]{2}", said), said
        assert "login secret (shown this once" in said
    finally:
        server.stop()
    monkeypatch.undo()
    # The secret is printed once: the next start finds it and says nothing of it.
    again = build_station(AppOptions(station="127.0.0.1:0", data_dir=tmp_path, patient=PATIENT), StationHub())
    again.stop()
    assert "login secret" not in capsys.readouterr().err
    with pytest.raises(StationError, match="--station 127.0.0.1:0: .*not a readable PEM certificate"):
        build_station(AppOptions(station="127.0.0.1:0", data_dir=tmp_path, station_cert=tmp_path / "none.pem",
                                 station_key=tmp_path / "none.key"), StationHub())
