"""The station in a real headless chromium over the demo feed: log in, plots update, take the lock, pause and resume,
change a parameter and see the fake game's reply (a value off the step's grid is valid), a second browser watches
and is refused control, a wrong secret and an expired session are refused. Screenshots go to $STATION_SHOTS (or the
test's tmp folder) to be looked at."""
from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.station.conftest import Station, make_station, wait_for

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)),
                                reason="needs Debian's chromium and chromedriver (apt-get install chromium "
                                       "chromium-driver; `make test` installs them)")
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
from selenium.common.exceptions import (  # noqa: E402
    NoSuchElementException,
    StaleElementReferenceException,
    WebDriverException,
)
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

TIMEOUT_S = 60.0        # a stall guard on a busy machine, never a speed budget


def browser(profile_dir: Path) -> Any:
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", f"--user-data-dir={profile_dir}", "--window-size=1280,1000"):
        options.add_argument(flag)
    try:
        return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    except WebDriverException as exc:
        pytest.skip(f"chromium would not start here: {exc.msg}")


@pytest.fixture
def shots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("STATION_SHOTS") or tmp_path / "shots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture
def cohort_station(tmp_path: Path) -> Iterator[Station]:
    from profiles.cohort import CohortSpec, write_cohort

    write_cohort(tmp_path / "data", CohortSpec(patients=1, weeks=2, cut_off=False))
    yield from make_station(tmp_path / "data", patient="C-01")


def text(driver: Any, css: str) -> str:
    """The element's text, or "" while it is not there (a page mid-navigation, a card being rebuilt): the waits
    poll this, so a slow page load is waited for instead of failing on the first look."""
    try:
        return str(driver.find_element(By.CSS_SELECTOR, css).text)
    except (NoSuchElementException, StaleElementReferenceException):
        return ""


def value(driver: Any, element_id: str) -> str | None:
    """An input's current value, or None while it is being rebuilt from a snapshot."""
    try:
        return driver.find_element(By.ID, element_id).get_attribute("value")
    except (NoSuchElementException, StaleElementReferenceException):
        return None


def click(driver: Any, element_id: str) -> None:
    """Click a button once it is enabled (a control enables when the lock message has been handled)."""
    def enabled() -> Any:
        try:
            button = driver.find_element(By.ID, element_id)
            return button.is_enabled() and button
        except (NoSuchElementException, StaleElementReferenceException):
            return None
    wait_for(enabled, TIMEOUT_S, f"#{element_id} to be enabled").click()


def wait_text(driver: Any, css: str, part: str, timeout_s: float = TIMEOUT_S) -> str:
    return str(wait_for(lambda: part in text(driver, css) and text(driver, css), timeout_s, f"{part!r} in {css}"))


def log_in(driver: Any, station: Station, name: str, secret: str | None = None) -> None:
    driver.get(station.url + "/login")
    driver.find_element(By.ID, "name").send_keys(name)
    driver.find_element(By.ID, "secret").send_keys(secret or station.secret)
    driver.find_element(By.ID, "login").click()


def full_page(driver: Any, path: Path) -> None:
    """A screenshot of the whole page (the window grown to its height for a moment)."""
    width = int(driver.execute_script("return window.outerWidth"))
    height = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(width, max(1000, int(height) + 140))
    driver.execute_script("window.scrollTo(0, 0)")
    driver.save_screenshot(str(path))
    driver.set_window_size(width, 1000)


def test_the_station_in_a_browser(station: Station, tmp_path: Path, shots: Path) -> None:
    lee = browser(tmp_path / "chromium-lee")
    sam = None
    try:
        log_in(lee, station, "Dr Lee", secret="not-the-secret")
        wait_text(lee, ".message", "Wrong secret")
        assert "/login" in lee.current_url
        lee.save_screenshot(str(shots / "login-wrong-secret.png"))

        log_in(lee, station, "Dr Lee")
        wait_text(lee, "#banner", "Running")
        wait_text(lee, "#patient-id", "P-0042")
        assert text(lee, "#patient-id") == "P-0042" and "Sailor" in text(lee, "#patient-alias")
        wait_text(lee, "#my-name", "Dr Lee")
        assert text(lee, "#my-name") == "Dr Lee"
        # The plots move: a value's text and the plot's pixels change as snapshots arrive.
        speed = '[data-signal="gait.speed_kmh"] .signal-value'
        first = wait_text(lee, speed, "km/h")
        wait_for(lambda: text(lee, speed) != first, TIMEOUT_S, "the walking speed to change")
        pixels = 'return document.querySelector(\'[data-signal="emg.trapezius_left.rms_uv"] canvas\').toDataURL()'
        before = lee.execute_script(pixels)
        wait_for(lambda: lee.execute_script(pixels) != before, TIMEOUT_S, "the EMG plot to be redrawn")
        assert "\u00b5V" in text(lee, '[data-signal="emg.trapezius_left.rms_uv"] .signal-value')
        assert "\u00b0" in text(lee, '[data-signal="head.rotation_deg"] .signal-value')
        wait_for(lambda: text(lee, "#heart") not in ("", "-"), TIMEOUT_S, "the heart rate")
        assert lee.find_element(By.ID, "pause").get_attribute("disabled") is not None   # watching until taken
        full_page(lee, shots / "live-watching.png")
        station.game.force_lost = True
        wait_text(lee, "#banner", "SENSOR LOST: hand.left.pos_m")
        wait_text(lee, '[data-signal="hand.left.pos_m"] .signal-value', "LOST")
        wait_text(lee, "#lost-devices", "optical_markers")
        full_page(lee, shots / "live-sensor-lost.png")
        station.game.force_lost = False
        wait_text(lee, "#banner", "Running")

        click(lee, "take")
        wait_text(lee, "#lock-state", "You have control")
        click(lee, "pause")
        wait_text(lee, "#banner", "PAUSED")
        wait_text(lee, "#control-message", "Paused.")
        full_page(lee, shots / "live-paused.png")
        click(lee, "resume")
        wait_text(lee, "#banner", "Running")

        # A value outside the range reaches the game and comes back refused, with its sentence.
        reaches = lee.find_element(By.ID, "param-reaches")
        reaches.clear()
        reaches.send_keys("99")
        click(lee, "param-apply")
        wait_text(lee, "#param-message", "outside 3 to 40")
        full_page(lee, shots / "live-parameter-refused.png")
        reaches = lee.find_element(By.ID, "param-reaches")
        reaches.clear()
        reaches.send_keys("12")
        click(lee, "param-apply")
        wait_text(lee, "#param-message", "number of reaches 12")
        wait_for(lambda: value(lee, "param-reaches") == "12", TIMEOUT_S, "the form to show the game's new value")
        assert station.logged[-1] == {"what": "lantern_lift.reaches", "old": 10, "new": 12,
                                      "why": "from the station by Dr Lee"}
        assert station.store.load("P-0042").history[-1]["why"] == "from the station by Dr Lee"

        # A value off the step's grid (a goal's 1.943 m, step 0.05) is valid: no red outline. The arrow keys and the
        # - / + buttons still move by the step, onto its grid; the game takes the value as typed.
        height = lee.find_element(By.ID, "param-height_m")
        height.clear()
        height.send_keys("1.943")
        is_valid = "return [arguments[0].validity.valid, arguments[0].matches(':invalid')]"
        assert lee.execute_script(is_valid, height) == [True, False]
        assert height.get_attribute("step") == "any"
        full_page(lee, shots / "live-parameter-off-grid.png")
        height.send_keys(Keys.ARROW_UP)
        assert height.get_attribute("value") == "1.95"
        lee.find_element(By.CSS_SELECTOR, '[data-step-for="height_m"].step-less').click()
        lee.find_element(By.CSS_SELECTOR, '[data-step-for="height_m"].step-less').click()
        assert height.get_attribute("value") == "1.85"
        height.clear()
        height.send_keys("1.943")
        click(lee, "param-apply")
        wait_text(lee, "#param-message", "target height 1.943")
        assert station.logged[-1]["what"] == "lantern_lift.height_m" and station.logged[-1]["new"] == 1.943

        # A second browser watches: its controls are disabled, and asking for control is refused.
        sam = browser(tmp_path / "chromium-sam")
        log_in(sam, station, "Sam")
        wait_text(sam, "#lock-state", "Dr Lee has control")
        assert sam.find_element(By.ID, "pause").get_attribute("disabled") is not None
        assert sam.find_element(By.ID, "param-apply").get_attribute("disabled") is not None
        sam.find_element(By.ID, "take").click()
        wait_text(sam, "#control-message", "Dr Lee has control; you are watching")
        sam.set_window_size(800, 1000)          # a tablet held upright: nothing may overlap
        full_page(sam, shots / "live-second-browser-watching-narrow.png")
        sam.set_window_size(1280, 1000)
        paused_before = sum(1 for c in station.game.history if c["what"] == "minigame.end")
        assert paused_before == 0 and not station.game.paused

        # Haptic strength from the holder's slider (the game's reply is shown).
        Select(lee.find_element(By.ID, "start-game")).select_by_value("temple_of_magupta")
        click(lee, "start")
        wait_text(lee, "#minigame-name", "Temple of Magupta")
        wait_text(sam, "#minigame-name", "Temple of Magupta")

        # The sessions tab and the report link.
        lee.find_element(By.ID, "tab-sessions").click()
        wait_text(lee, "#sessions-note", "No sessions recorded yet")
        lee.save_screenshot(str(shots / "sessions-empty.png"))
        lee.find_element(By.ID, "tab-live").click()

        # Both sessions expire (the station's clock jumps past their 8 hours): both pages go to the login.
        station.clock.advance(8 * 3600 + 5)
        for driver in (lee, sam):
            wait_for(lambda d=driver: "/login" in d.current_url, TIMEOUT_S, "the expired page to leave")
            wait_text(driver, ".message", "Your session ended")
        lee.save_screenshot(str(shots / "login-expired.png"))
        lee.get(station.url + "/")
        assert "/login" in lee.current_url
    finally:
        lee.quit()
        if sam is not None:
            sam.quit()


def test_sessions_tab_and_report_in_a_browser(cohort_station: Station, tmp_path: Path, shots: Path) -> None:
    station = cohort_station
    driver = browser(tmp_path / "chromium")
    try:
        log_in(driver, station, "Dr Lee")
        wait_text(driver, "#banner", "Running")
        driver.find_element(By.ID, "tab-sessions").click()
        wait_for(lambda: len(driver.find_elements(By.CSS_SELECTOR, "#sessions-table tbody tr")) >= 2, TIMEOUT_S,
                 "the sessions table")
        driver.save_screenshot(str(shots / "sessions.png"))
        driver.get(station.url + "/report")
        wait_for(lambda: "Progress report" in driver.page_source, TIMEOUT_S, "the report")
        assert driver.execute_script("return document.images.length") >= 1
        assert driver.execute_script("return Array.from(document.images).every(i => i.naturalWidth > 0)")
        driver.save_screenshot(str(shots / "report.png"))
    finally:
        driver.quit()
