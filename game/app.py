"""The Panda3D application: builds the services, runs the flow, ticks the frame.

The host (``host.build.build_app``) hands it the input layer (`game.inputs.GameInputs`) and the scenes; the app
hands each scene a `game.scene_services.SceneServices`, never itself.

Per frame, in order: the autoplay director (if any) queues its key presses, the controls turn presses
into actions, the simulated patient moves and publishes on the bus, the current scene updates, the haptic
feedback beats its heartbeat and follows the scene (`game.haptics_service`), notices fade. The time of all
that is the "logic + input" figure of the frame-time benchmark; rendering is timed
separately around Panda3D's own render task.
"""
from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from panda3d.core import ClockObject, Filename, loadPrcFileData

from game.inputs import GameInputs
from game.scene_services import SceneServices
from game.screen_fit import fit_2d_layer
from input_plugins.bus import BusReader
from profiles.datadir import DEMO_PATIENT_ID
from profiles.session_log import SessionLog
from profiles.store import ProfileStore

log = logging.getLogger(__name__)

AUTOPLAY_DT_S = 1 / 30     # the scripted run advances the game clock by this much per frame
MAX_DT_S = 0.1             # a stalled frame never makes the game jump further than this


@dataclass
class AppOptions:
    headless: bool = False
    autoplay: bool = False
    screenshots: Path | None = None
    data_dir: Path = Path(".magupta-data")
    seconds: float | None = None           # stop after this long: game time on a stepped clock, else wall time
    resolution: tuple[int, int] = (1280, 720)
    fullscreen: bool = False
    patient: str = DEMO_PATIENT_ID
    alias: str = ""                        # display name of a new profile
    minigame_dirs: list[Path] = field(default_factory=list)
    play: list[str] | None = None          # autoplay only these mini-games
    max_frames: int | None = None          # stop after this many frames (benchmarks)
    fixed_dt_s: float | None = None        # advance a stepped clock by this per frame (autoplay, tests)
    timing_json: Path | None = None        # write per-scene frame timing here on exit (benchmarks)
    autoplay_dwell_frames: int = 4         # frames autoplay waits in each scene before acting
    rig: Path | None = None                # the input graph (default rigs/simulated.yaml)
    connect: str | None = None             # HOST:PORT of a separate input process instead of a rig
    record: Path | None = None             # record every sample the game receives to this file
    graph_rate_hz: float = 250.0           # how often the input thread polls the graph (live runs)
    render_every_frame: bool | None = None  # None: every frame unless autoplaying, which renders only its shots
    station: str | None = None             # HOST:PORT of the therapist's station (`station.server`), None: none
    station_cert: Path | None = None       # its TLS certificate (PEM); off loopback a self-signed one if None
    station_key: Path | None = None        # the certificate's private key (PEM)
    ar: bool = False                       # the webcam's image behind the 3D scene, registered to the table marker

    @property
    def stepped_dt_s(self) -> float | None:
        """Game seconds per frame on a stepped clock (autoplay, tests); None: the game runs on the wall clock."""
        return self.fixed_dt_s or (AUTOPLAY_DT_S if self.autoplay else None)


def configure_panda(options: AppOptions) -> None:
    width, height = options.resolution
    prc = [f"win-size {width} {height}", "window-title Magupta", "framebuffer-alpha false",
           f"fullscreen {'#t' if options.fullscreen else '#f'}", "sync-video false" if options.headless else "",
           "notify-level-device error", "notify-level-display error", "default-directnotify-level warning"]
    if options.headless:
        # The software renderer first tries X11; without a display that attempt only adds noise.
        prc += ["load-display p3tinydisplay", "window-type offscreen", "audio-library-name null",
                "print-pipe-types false", "notify-level-x11display fatal", "notify-level-device fatal"]
    loadPrcFileData("magupta", "\n".join(line for line in prc if line))


class MaguptaApp:
    """Owns the ShowBase and the services every scene uses. Built by the host, which hands it the input layer
    and the scenes (``host.build.build_app(options)``), and the rig's haptic output if it has one (``haptics``, a
    `haptics.output.HapticOutput`), and the therapist's station if one is served (``station_hub``, a
    `station.hub.StationHub`, and its ``station_server``, stopped on quit); Panda3D must be configured first
    (`configure_panda`)."""

    def __init__(self, options: AppOptions, inputs: GameInputs, scenes: Mapping[str, Any],
                 haptics: Any = None, station_hub: Any = None, station_server: Any = None) -> None:
        from direct.showbase.ShowBase import ShowBase  # after the PRC is set

        self.options = options
        self.scenes = scenes
        self.base = ShowBase(windowType="offscreen" if options.headless else None)
        self.render, self.camera = self.base.render, self.base.camera
        # Screens are laid out for 16:9; a narrower screen shows the whole 2D layer, fitted to its width.
        self.aspect2d, self.aspect = fit_2d_layer(self.base.aspect2d, self.base.getAspectRatio())
        self.base.disableMouse()
        self.base.camLens.setFov(70)
        self.base.camLens.setNearFar(0.1, 2000)

        self.fixed_dt_s = options.stepped_dt_s
        self.clock, self.bus, self.keys, self.graph = inputs.clock, inputs.bus, inputs.keys, inputs.graph
        self.bus_reader = BusReader(self.bus)
        self.recorder = inputs.recorder
        self.simulator = inputs.simulator     # the simulated patient's switches (F8), None on other rigs
        self.calibration = inputs.calibration
        self.graph.open()
        # With a stepped clock the game polls the graph once per frame (deterministic); live, a thread does.
        if not self.fixed_dt_s:
            self.graph.start(options.graph_rate_hz)
        self._build_shell(options)
        self.ar = None
        if options.ar:
            from game.ar_view import ARView
            self.ar = ARView.from_base(self.base, self.bus, notify=self.notices.post)
        self._load_patient(options, inputs, haptics)
        self._find_minigames(options)

        from game.flow import GameFlow
        self.flow = GameFlow(self, on_change=self._on_scene_change)
        self.services = self._scene_services()
        self.scene = None
        self._scene_label = "boot"
        self._shots = 0
        self._frames = 0
        self._started_wall = time.monotonic()
        self._render_started = 0.0
        self._one_off = False
        self._stopped = False
        self.director = None
        if options.autoplay:
            from game.autoplay import Director
            self.director = Director(self, options.play, dwell_frames=options.autoplay_dwell_frames)
        # A scripted run draws only the frames it shoots: the logic still runs every stepped frame, so what it
        # plays is the same, and the tour runs many times faster than real time on the software renderer.
        render_every = options.render_every_frame
        self._draw_only_shots = (not render_every) if render_every is not None else bool(options.autoplay)
        if self._draw_only_shots:
            self.base.win.setActive(False)
        self._started_game_s = self.clock()
        self.base.taskMgr.add(self._frame, "magupta-frame", sort=0)
        self.base.taskMgr.add(self._before_render, "magupta-before-render", sort=49)
        self.base.taskMgr.add(self._after_render, "magupta-after-render", sort=51)
        self.flow.go("Ship")
        self.station = None
        if station_hub is not None:
            from game.station_link import StationLink
            self.station = StationLink(self, station_hub, server=station_server)

    def _build_shell(self, options: AppOptions) -> None:
        """Controls, the frame timer, notices, the overlays and the avatar's skeleton."""
        from game.avatar import load_skeleton
        from game.controls import Controls
        from game.frame_timer import FrameTimer
        from game.notices import NoticeBoard
        from game.overlays import Overlays, register_text_properties
        self.controls = Controls()
        self.controls.bind(self.base)
        self.timer = FrameTimer()
        self.notices = NoticeBoard(self.aspect2d, self.aspect)
        register_text_properties()
        self.overlays = Overlays(self.aspect2d, self.aspect, self.bus)
        self.skeleton = load_skeleton()

    def _load_patient(self, options: AppOptions, inputs: GameInputs, haptic_output: Any = None) -> None:
        """The profile, its inventory and settings, this session's log and data files, the haptic feedback and the
        sounds."""
        from game.audio import Audio
        from game.haptics_service import HapticsService
        from game.rewards import Inventory, RewardRules
        from game.session_data import SessionData
        self.data_dir = Path(options.data_dir)
        self.rules = RewardRules.load()
        self.store = ProfileStore(self.data_dir)
        self.profile = self.store.load_or_create(options.patient, options.alias)
        self.inventory = Inventory.from_dict(self.profile.inventory, str(self.store.path(options.patient)))
        self.settings = self.profile.minigame_settings      # the therapist's values per mini-game
        self.results = self.profile.last_results            # each mini-game's measures from last time
        self.session = SessionLog.open(self.data_dir, options.patient, clock=self.clock)
        self.session_data = SessionData(self.session.folder, self.bus, self.clock(), inputs.record_input)
        self.haptics = HapticsService(haptic_output, self.profile, record=self.session_data.haptic,
                                      event=self.session.event, notify=self.notices.post,
                                      session_start_s=self.session_data.start_s, clock=self.clock)
        self.haptics.start()
        self.audio = Audio(self.base, self.data_dir / "cache" / "sounds")

    def _find_minigames(self, options: AppOptions) -> None:
        from game.discovery import BUILTIN_DIR, discover
        report = discover([BUILTIN_DIR, *options.minigame_dirs])
        self.minigames = report.games
        for notice in report.notices:
            self.notices.post(notice)
            self.session.event("notice", text=notice)
            log.warning(notice)

    def _scene_services(self) -> SceneServices:
        """The part of the app a scene may use."""
        return SceneServices(
            render=self.render, aspect2d=self.aspect2d, camera=self.camera, aspect=self.aspect,
            set_background=self.setBackgroundColor, skeleton=self.skeleton, controls=self.controls, flow=self.flow,
            bus=self.bus, bus_reader=self.bus_reader, quit=self.quit, profile=self.profile, store=self.store,
            save_profile=self.save_profile, inventory=self.inventory, rules=self.rules, settings=self.settings,
            results=self.results, session=self.session, record_movement=self.record_movement, audio=self.audio,
            notices=self.notices, minigames=self.minigames, calibration=self.calibration,
            scripted=self.fixed_dt_s is not None, haptics=self.haptics)

    # --- the stage the flow drives ---------------------------------------------------------------
    def show(self, scene: str, **kwargs) -> None:
        self.controls.release_all()
        self._one_off = True
        self.scene = self.scenes[scene](self.services)
        self.scene.enter(**kwargs)
        self._scene_label = getattr(self.scene, "label", scene)
        self.haptics.scene_entered(self.scene)

    def hide(self) -> None:
        if self.scene is not None:
            self.haptics.scene_left()
            self.scene.exit()
            self.scene = None

    def _on_scene_change(self, previous: str, state: str, kwargs: dict) -> None:
        self.session.event("scene", previous=previous, scene=state,
                           **{k: v for k, v in kwargs.items() if isinstance(v, (str, int, float))})

    # --- per frame -------------------------------------------------------------------------------
    def _frame(self, task):
        started = time.perf_counter()
        if self.fixed_dt_s:
            dt = self.fixed_dt_s
            self.clock.advance(dt)
        else:
            dt = min(MAX_DT_S, ClockObject.getGlobalClock().getDt())
        if self.fixed_dt_s and self.options.connect:
            self._keep_pace_with_the_feed()
        if self.director:
            self.director.update(dt)
        if self._stopped:          # the director (or a menu) just quit: nothing more this frame
            return task.done
        from game.controls import PATIENT_ACTIONS
        self.controls.begin_frame()
        self.keys.update(self.controls.held_set(PATIENT_ACTIONS), self.controls.pressed_set(PATIENT_ACTIONS))
        if self.fixed_dt_s:
            self.graph.poll()
        if self.controls.consume("screenshot"):
            self.screenshot("key")
        if self.controls.consume("help"):
            self.overlays.toggle_help()
        if self.controls.consume("panel"):
            self.overlays.toggle_panel()
        if self.controls.consume("haptics_off"):
            self.haptics.toggle_therapist_off()
        if self.controls.consume("sim_unplug") and self.simulator is not None:
            if self.simulator.connected:
                self.simulator.unplug()
            else:
                self.simulator.plug()
            self.notices.post("Simulated sensors " + ("plugged in" if self.simulator.connected else "unplugged"))
        if self.scene is not None:
            self.scene.update(dt)
        if self.ar is not None:
            self.ar.update()                # after the scene placed its camera: while AR tracks, AR places it
        self.haptics.frame(dt, self.scene)
        if self.station is not None:
            self.station.frame(dt)          # the station's commands, and its snapshot at 30 Hz
        self.session_data.frame(self.clock())
        self.notices.update(dt)
        self.overlays.update(dt)
        self._report_devices(dt)
        self.timer.add_logic(self._scene_label, (time.perf_counter() - started) * 1000, one_off=self._one_off)
        self._one_off = False
        self._frames += 1
        if self.options.seconds is not None and self.run_seconds() > self.options.seconds:
            log.warning("stopping: the run reached --seconds %s", self.options.seconds)
            self.session.event("stopped", reason="--seconds reached", game_s=round(self.clock(), 3))
            self.quit()
        elif self.options.max_frames is not None and self._frames >= self.options.max_frames:
            self.quit()
        return task.cont

    def _keep_pace_with_the_feed(self) -> None:
        """A stepped run fed over ``--connect`` never runs ahead of real time: the process feeding it does not
        know our clock, and its samples would age faster than they arrive. Slower than real time is fine."""
        ahead_s = (self.clock() - self._started_game_s) - (time.monotonic() - self._started_wall)
        if ahead_s > 0:
            time.sleep(ahead_s)

    def run_seconds(self) -> float:
        """How long this run has gone: game seconds on a stepped clock (a slow machine plays the same), else wall."""
        if self.fixed_dt_s:
            return self.clock() - self._started_game_s
        return time.monotonic() - self._started_wall

    def _report_devices(self, dt_s: float) -> None:
        """Tell the player and the log when a device is lost or back (checked twice a second)."""
        self._device_check_s = getattr(self, "_device_check_s", 0.0) + dt_s
        if self._device_check_s < 0.5:
            return
        self._device_check_s = 0.0
        lost_now = {node.type_name: node.last_error for node in self.graph.nodes if node.lost}
        previous = getattr(self, "_lost_devices", {})
        for name in sorted(set(lost_now) - set(previous)):
            self.notices.post(f"Input {name} lost: {lost_now[name]}; retrying")
            self.session.event("device_lost", device=name, error=lost_now[name])
        for name in sorted(set(previous) - set(lost_now)):
            self.notices.post(f"Input {name} is back")
            self.session.event("device_back", device=name)
        self._lost_devices = lost_now

    def _before_render(self, task):
        self._render_started = time.perf_counter()
        return task.cont

    def _after_render(self, task):
        self.timer.add_render(self._scene_label, (time.perf_counter() - self._render_started) * 1000)
        return task.cont

    # --- services for scenes ---------------------------------------------------------------------
    def screenshot(self, tag: str) -> Path | None:
        """Save what is on screen as ``<scene>-<tag>-NN.png`` in ``--screenshots`` (or the data dir)."""
        folder = Path(self.options.screenshots or self.data_dir / "screenshots")
        folder.mkdir(parents=True, exist_ok=True)
        self._shots += 1
        path = folder / f"{self._scene_label}-{tag}-{self._shots:02d}.png"
        window = self.base.win
        if self._draw_only_shots:
            window.setActive(True)
            # Two frames: the first after frames that were never drawn builds what the scene added (text, cards).
            self.base.graphicsEngine.renderFrame()
        self.base.graphicsEngine.renderFrame()   # make sure the picture shows this frame's state
        window.saveScreenshot(Filename.fromOsSpecific(str(path)))
        if self._draw_only_shots:
            window.setActive(False)
        self._one_off = True
        self.session.event("screenshot", path=str(path))
        return path

    def record_movement(self, game: str, kind: str, fields: dict) -> None:
        """One movement of a mini-game: into the event log and the session's movement tables."""
        self.session.event(kind, game=game, **fields)
        self.session_data.movement(fields.get("movement", kind), {"game": game, **fields})

    def save_profile(self) -> None:
        self.profile.inventory = self.inventory.to_dict()
        self.store.save(self.profile)

    # The scenes save after each change; all of it lives in the one profile file.
    save_inventory = save_results = save_settings = save_profile

    def setBackgroundColor(self, *rgba) -> None:
        self.base.setBackgroundColor(*rgba)

    def quit(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        if self.station is not None:
            self.station.close()            # no more commands from the station while the session closes
        if self.options.timing_json:
            import json
            Path(self.options.timing_json).write_text(json.dumps(self.timer.summary(), indent=2))
        self.hide()
        if self.ar is not None:
            self.ar.close()                 # the scene's camera and lens back, the webcam's card gone
        self.graph.close()
        self.haptics.close()        # every motor off; its last commands into haptics.csv before that closes
        self.session_data.close()
        if self.recorder is not None:
            self.recorder.close()
        self.save_inventory()
        self.session.close({"frames": self._frames, "points": self.inventory.points(self.rules),
                            "tablets": list(self.inventory.tablets), "notices": list(self.notices.all),
                            "refused_transitions": self.flow.refusals})
        self.base.taskMgr.stop()

    def run(self) -> None:
        # Closing the window or Ctrl-C still closes the session properly (saved, summary written).
        self.base.exitFunc = self.quit
        try:
            self.base.run()
        except KeyboardInterrupt:
            pass
        finally:
            self.quit()
            self.base.destroy()
