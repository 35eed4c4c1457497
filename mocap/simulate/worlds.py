"""Worlds: descriptions of the labs the motion-capture engine must work in, and trials drawn from them.

A `World` says what a kind of lab does: which marker set it sews (`mocap.simulate.marker_sets`), how precisely,
how much the skin slides (`mocap.simulate.soft_tissue`), who its subjects are (heights, proportions, joint
centres), how fast its cameras run, how long and how well the calibration routine is done
(`mocap.simulate.routines`), and how many ghosts and occlusions its cameras make. A seed draws one subject and one
session in that world; nothing about a world depends on a seed.

``TUNING_SEEDS`` may be looked at while building calibration and tracking; ``REPORT_SEEDS`` are for the report
only (they are disjoint from every seed the other benchmarks use).

>>> trial = world_trial("plugin_gait_120hz", TUNING_SEEDS[0], seconds=2.0)
>>> trial.rate_hz, trial.points_mm.shape[0], len(trial.layout.names)
(120.0, 240, 39)
>>> again = world_trial(WORLDS["plugin_gait_120hz"], TUNING_SEEDS[0], seconds=2.0)
>>> bool(np.array_equal(trial.points_mm, again.points_mm, equal_nan=True))
True
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from mocap.simulate.body import PROPORTION_JITTER, Body, random_body
from mocap.simulate.marker_sets import BUILDERS, build_marker_set
from mocap.simulate.markers import Artefacts, capture
from mocap.simulate.motion import Motion, gym_motion, pose
from mocap.simulate.routines import add_stepping, exercise_blocks
from mocap.simulate.soft_tissue import positions_with_skin_mm, skin_displacement_m
from mocap.simulate.trial import Trial, shuffle_channels

ROUTINES = ("gym", "blocks", "blocks_partial")


@dataclass(frozen=True)
class World:
    """One kind of lab. Lengths in mm unless named otherwise; rates per second."""
    name: str
    marker_set: str                  # a key of `mocap.simulate.marker_sets.BUILDERS`
    rate_hz: float
    seconds: float                   # the calibration trial's length
    description: str = ""
    control: bool = False            # the benchmarks' own world, kept as the reference
    # Who the subjects are.
    height_range_m: tuple[float, float] = (1.50, 1.95)
    proportion_jitter: float = PROPORTION_JITTER
    joint_jitter: float = 0.0
    # How the markers sit.
    placement_sd_mm: float = 0.0
    soft_tissue_mm: float = 0.0
    # What the subject does.
    routine: str = "gym"             # one of `ROUTINES`
    stepping_bouts_per_min: float = 0.0
    # What the cameras make of it.
    noise_sd_mm: float = 1.0
    occlusion_fraction: float = 0.08
    occlusion_burst_s: tuple[float, float] = (0.1, 1.0)
    jump_probability: float = 0.3
    ghosts_per_s: float = 2.0
    ghost_life_s: tuple[float, float] = (0.02, 0.4)
    static_reflections: int = 0

    def __post_init__(self) -> None:
        if self.marker_set not in BUILDERS:
            raise ValueError(f"world {self.name!r}: marker_set {self.marker_set!r} is not one of "
                             f"{', '.join(BUILDERS)}")
        if self.routine not in ROUTINES:
            raise ValueError(f"world {self.name!r}: routine {self.routine!r} is not one of {', '.join(ROUTINES)}")
        if not (self.rate_hz > 0 and self.seconds > 0):
            raise ValueError(f"world {self.name!r}: rate_hz and seconds must be positive")

    def artefacts(self) -> Artefacts:
        """The camera artefacts, for `mocap.simulate.markers.capture` (soft tissue is applied before it)."""
        return Artefacts(noise_sd_mm=self.noise_sd_mm, soft_tissue_mm=0.0,
                         occlusion_fraction=self.occlusion_fraction, occlusion_burst_s=self.occlusion_burst_s,
                         jump_probability=self.jump_probability, ghosts_per_s=self.ghosts_per_s,
                         ghost_life_s=self.ghost_life_s, static_reflections=self.static_reflections)

    def summary(self) -> dict[str, object]:
        """The world's description for a benchmark's report."""
        return {"marker_set": self.marker_set, "rate_hz": self.rate_hz, "seconds": self.seconds,
                "description": self.description, "control": self.control,
                "height_range_m": list(self.height_range_m), "proportion_jitter": self.proportion_jitter,
                "joint_jitter": self.joint_jitter, "placement_sd_mm": self.placement_sd_mm,
                "soft_tissue_mm": self.soft_tissue_mm, "routine": self.routine,
                "stepping_bouts_per_min": self.stepping_bouts_per_min,
                "occlusion_fraction": self.occlusion_fraction, "occlusion_burst_s": list(self.occlusion_burst_s),
                "ghosts_per_s": self.ghosts_per_s, "static_reflections": self.static_reflections}


ADULTS = (1.50, 1.95)
EVERYONE = (1.20, 2.00)       # older children to tall adults
CHILDREN = (1.05, 1.45)
WIDE_PROPORTIONS = 0.15       # ±15 % per limb, as in Winter's tables' spread across children and adults
HEAVY_OCCLUSION = (0.3, 2.5)  # seconds: an arm across the chest, a turn away from the cameras

_WORLDS = (
    World("thesis36_60hz", "thesis36", 60.0, 20.0, control=True,
          description="the calibration benchmark's own world: the thesis suit, adults within ±8 %, gym motion, "
                      "no soft tissue, 8 % occlusion in short bursts, 2 ghosts/s"),
    World("thesis36_lab_60hz", "thesis36", 60.0, 20.0,
          description="the thesis suit in a real clinic: anyone 1.2-2 m within ±15 % with joint centres off the "
                      "bone lines, 6 mm soft tissue, the gym motion part by part, stepping, long occlusions, "
                      "fewer but longer-lived ghosts and two static reflections",
          height_range_m=EVERYONE, proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.15, soft_tissue_mm=6.0,
          routine="blocks", stepping_bouts_per_min=3.0, occlusion_fraction=0.05, occlusion_burst_s=HEAVY_OCCLUSION,
          ghosts_per_s=0.3, ghost_life_s=(0.2, 2.0), static_reflections=2),
    World("plugin_gait_120hz", "plugin_gait", 120.0, 20.0,
          description="a gait lab: Plug-in Gait's 39 landmarks placed within ~1 cm, adults ±12 %, 8 mm soft "
                      "tissue, the routine part by part, 5 % occlusion, 1 ghost/s",
          proportion_jitter=0.12, joint_jitter=0.1, placement_sd_mm=10.0, soft_tissue_mm=8.0, routine="blocks",
          occlusion_fraction=0.05, occlusion_burst_s=(0.1, 1.5), ghosts_per_s=1.0),
    World("plugin_gait_100hz_steps", "plugin_gait", 100.0, 30.0,
          description="Plug-in Gait on anyone 1.2-2 m, ±15 %, the routine partly done (45-100 % of the range) "
                      "and stepping around, 30 s",
          height_range_m=EVERYONE, proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.15, placement_sd_mm=12.0,
          soft_tissue_mm=8.0, routine="blocks_partial", stepping_bouts_per_min=4.0, occlusion_fraction=0.06,
          occlusion_burst_s=HEAVY_OCCLUSION, ghosts_per_s=1.0),
    World("clusters_100hz", "clusters", 100.0, 20.0,
          description="CAST-style rigid plates (52 markers), plates sliding 10 mm on the skin, ±15 %, heavy "
                      "occlusion and 3 ghosts/s plus reflections",
          proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.15, placement_sd_mm=10.0, soft_tissue_mm=10.0,
          routine="blocks", occlusion_fraction=0.1, occlusion_burst_s=HEAVY_OCCLUSION, ghosts_per_s=3.0,
          ghost_life_s=(0.05, 1.0), static_reflections=2),
    World("clusters_200hz", "clusters", 200.0, 10.0,
          description="plates at 200 Hz, 10 s, the whole gym motion at once, 5 mm soft tissue",
          proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.1, placement_sd_mm=5.0, soft_tissue_mm=5.0,
          occlusion_fraction=0.05, ghosts_per_s=2.0),
    World("sparse_60hz_long", "sparse", 60.0, 60.0,
          description="two markers a segment (30), a 60 s session with the routine part by part and stepping, "
                      "4 mm soft tissue",
          height_range_m=EVERYONE, proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.1, soft_tissue_mm=4.0,
          routine="blocks", stepping_bouts_per_min=2.0, occlusion_fraction=0.06, occlusion_burst_s=HEAVY_OCCLUSION,
          ghosts_per_s=1.0),
    World("thesis36_children_100hz", "thesis36", 100.0, 15.0,
          description="children 1.05-1.45 m, ±15 %, the routine partly done and stepping, 15 s",
          height_range_m=CHILDREN, proportion_jitter=WIDE_PROPORTIONS, joint_jitter=0.15, soft_tissue_mm=4.0,
          routine="blocks_partial", stepping_bouts_per_min=4.0, occlusion_fraction=0.06, ghosts_per_s=1.0),
    World("sparse_120hz", "sparse", 120.0, 10.0,
          description="two markers a segment at 120 Hz, a 10 s trial of the whole gym motion",
          proportion_jitter=0.12, joint_jitter=0.1, soft_tissue_mm=3.0, occlusion_fraction=0.05,
          ghosts_per_s=1.0),
)
WORLDS: dict[str, World] = {w.name: w for w in _WORLDS}

# Seeds: the calibration and tracking benchmarks use 1-80, 100-700s; interaction uses 1000-1009.
TUNING_SEEDS: tuple[int, ...] = tuple(range(3101, 3141))
REPORT_SEEDS: tuple[int, ...] = tuple(range(3901, 3941))


@dataclass
class WorldTrial(Trial):
    """A `Trial` drawn from a world, with what only the world knows."""
    world: World | None = None
    take: int = 0
    exact_mm: np.ndarray | None = None          # (frames, markers, 3): with soft tissue, before the cameras
    skin_mm: np.ndarray | None = None           # (frames, markers, 3): the soft-tissue slide, segment frame
    plate_of: np.ndarray | None = None          # (markers,): the cluster plate of each marker, -1 on the skin
    ghost_frames: np.ndarray | None = None      # (ghosts,): how many frames each ghost track lives


def _world(world: World | str) -> World:
    if isinstance(world, World):
        return world
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; choose one of {', '.join(WORLDS)}")
    return WORLDS[world]


def _motion(world: World, body_rng: np.random.Generator, body: Body, seconds: float) -> Motion:
    if world.routine == "gym":
        motion = gym_motion(body, body_rng, seconds, world.rate_hz)
    else:
        partial = (0.45, 1.0) if world.routine == "blocks_partial" else (1.0, 1.0)
        motion = exercise_blocks(body, body_rng, seconds, world.rate_hz, amplitude=partial)
    bouts = int(round(world.stepping_bouts_per_min * seconds / 60.0))
    add_stepping(body, motion, body_rng, bouts)
    return motion


def world_trial(world: World | str, seed: int, seconds: float | None = None, take: int = 0) -> WorldTrial:
    """One subject of ``world`` (drawn from ``seed``) doing the world's routine for ``seconds`` (the world's
    length by default). ``take`` numbers the recordings of the same subject in the same suit: take 0 to calibrate,
    take 1 to track, each with its own motion, skin and camera artefacts."""
    w = _world(world)
    length_s = w.seconds if seconds is None else float(seconds)
    key = zlib.crc32(w.name.encode())
    subject_rng = np.random.default_rng([seed, key, 0])
    body = random_body(subject_rng, height_range_m=w.height_range_m, proportion_jitter=w.proportion_jitter,
                       joint_jitter=w.joint_jitter)
    layout, plate_of = build_marker_set(w.marker_set, body, subject_rng, w.placement_sd_mm)
    take_rng = np.random.default_rng([seed, key, 1 + take])
    motion = _motion(w, take_rng, body, length_s)
    motion.label = f"{w.name} take {take}: {motion.label}"
    centres_m, rotations = pose(body, motion)
    skin_m = skin_displacement_m(body, layout, plate_of, motion, w.soft_tissue_mm, take_rng)
    exact = positions_with_skin_mm(layout, centres_m, rotations, skin_m)
    captured = capture(exact, w.rate_hz, w.artefacts(), take_rng)
    points, identity = shuffle_channels(captured.positions_mm, captured.ghosts_mm, take_rng)
    return WorldTrial(w.rate_hz, points, identity, body, layout, motion, centres_m * 1000.0, captured.positions_mm,
                      world=w, take=take, exact_mm=exact, skin_mm=skin_m * 1000.0, plate_of=plate_of,
                      ghost_frames=np.array([int(np.isfinite(g[:, 0]).sum()) for g in captured.ghosts_mm], dtype=int))


def main(argv: list[str] | None = None) -> int:
    """``python -m mocap.simulate.worlds [WORLD --seed N --take K --seconds S --out PREFIX]``: without a world,
    the worlds as JSON; with one, its trial as PREFIX.c3d (anonymous channels, as `python -m mocap simulate`
    writes) and PREFIX.truth.npz / .yaml, to run ``python -m mocap calibrate`` and ``track`` on."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from mocap.simulate.trial import save_trial
    parser = argparse.ArgumentParser(prog="python -m mocap.simulate.worlds", description=main.__doc__)
    parser.add_argument("world", nargs="?", help=f"one of {', '.join(WORLDS)}")
    parser.add_argument("--seed", type=int, default=TUNING_SEEDS[0])
    parser.add_argument("--take", type=int, default=0, help="0: the calibration trial; 1, 2 ...: later takes")
    parser.add_argument("--seconds", type=float, default=None, help="default: the world's length")
    parser.add_argument("--out", help="prefix of the files to write")
    args = parser.parse_args(argv)
    if args.world is None:
        print(json.dumps({name: w.summary() for name, w in WORLDS.items()}, indent=1))
        return 0
    if args.out is None:
        parser.error("--out PREFIX is needed to write a world's trial")
    try:
        trial = world_trial(args.world, args.seed, args.seconds, args.take)
    except ValueError as error:
        print(f"worlds: {error}", file=sys.stderr)
        return 2
    c3d, npz, yml = save_trial(trial, Path(args.out))
    print(json.dumps({"c3d": str(c3d), "truth": [str(npz), str(yml)], "world": args.world, "seed": args.seed,
                      "take": args.take, "frames": int(trial.points_mm.shape[0]), "rate_hz": trial.rate_hz,
                      "markers": len(trial.layout.names), "height_m": round(trial.body.height_m, 3),
                      "motion": trial.motion.label}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
