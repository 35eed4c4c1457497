"""ArUco marker poses against the ground truth of rendered images (issue 25's goal: translation within 1 % of the
distance, rotation within 1°).

A 1280×720 webcam (f = 1000 px, a 65° lens, mild barrel distortion k1 = -0.08, k2 = 0.05) looks at one marker per
image: DICT_4X4_50, sides 50, 80 and 120 mm, 0.3-1.5 m away (uniform), tilted 0-60° from facing the camera (uniform,
about a random axis), spun at random in its plane, anywhere in the picture; with sensor noise (0-4 grey levels SD),
blur (0-1 px SD), a lighting gradient (0-40 %) and clutter on the table. Seed s draws its images; the detector was
tuned on seeds 0-4 (`TUNING_SEEDS`), and only the report seeds 100-104 are reported.

Measured, each beside a baseline in the same run on the same images:

- **accuracy**: translation error as % of the true distance, rotation error (deg), median, p95 and max, detection
  rate, and the share within the goal; broken down by the marker's size in the image (its side, px) and its tilt.
  Ours: `input_plugins.aruco.detect` (OpenCV's corners, refined on the marker's edges, IPPE_SQUARE then
  Levenberg-Marquardt). Baseline: the textbook recipe, OpenCV's sub-pixel corners and ``solvePnP`` ITERATIVE with
  no refinement.
- **time per frame**, one core: `detect_markers` (what ``python -m input_plugins.aruco detect`` calls) on each image,
  median, against the baseline's detection + pose on the same images.

``python -m bench aruco``; ``MAGUPTA_ARUCO_IMAGES`` sets the images per seed (default 60).
"""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from bench.optical import one_core
from input_plugins.aruco.detect import Detector, as_grey, detect_markers
from input_plugins.aruco.markers import marker_corners_mm, rotation_error_deg
from input_plugins.aruco.render import QUIET_ZONE_CELLS, Look, PlacedMarker, render_markers
from mocap.optical.cameras import Camera

REPORT_SEEDS = (100, 101, 102, 103, 104)
TUNING_SEEDS = (0, 1, 2, 3, 4)
IMAGES_PER_SEED = 60
MARKER_SIZES_MM = (50.0, 80.0, 120.0)
DISTANCE_MM = (300.0, 1500.0)
TILT_DEG = (0.0, 60.0)
GOAL_TRANSLATION_PERCENT = 1.0
GOAL_ROTATION_DEG = 1.0
DICTIONARY = "DICT_4X4_50"
MARGIN_PX = 8


def webcam() -> Camera:
    """The benchmark's camera: a 720p webcam with a 65° lens."""
    return Camera("webcam", 1280, 720, K=[[1000.0, 0.0, 639.5], [0.0, 1000.0, 359.5], [0.0, 0.0, 1.0]],
                  dist=[-0.08, 0.05, 0.0, 0.0, 0.0], R=np.eye(3), t=np.zeros(3))


def _bar(iterable: Any, desc: str, total: int | None = None) -> Any:
    return tqdm(iterable, desc=f"aruco: {desc}", total=total, file=sys.stderr, leave=False)


def _round(value: Any, digits: int = 4) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


# --- the images ------------------------------------------------------------------------------------------------------
def random_case(camera: Camera, rng: np.random.Generator) -> dict[str, Any]:
    """One marker placed at random within the benchmark's ranges (whole, quiet zone included, in the picture)."""
    while True:
        marker_mm = float(rng.choice(MARKER_SIZES_MM))
        distance = float(rng.uniform(*DISTANCE_MM))
        tilt = float(rng.uniform(*TILT_DEG))
        pixel = rng.uniform([0, 0], [camera.width - 1, camera.height - 1])
        ray = np.append(camera.normalised(pixel[None])[0], 1.0)
        ray /= np.linalg.norm(ray)
        facing = _facing(-ray)                                  # the marker's z straight back along the ray
        axis = np.cross(ray, rng.normal(size=3))
        axis /= np.linalg.norm(axis)
        spin = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True).as_matrix()
        tilted = Rotation.from_rotvec(axis * np.radians(tilt)).as_matrix()
        rotation = tilted @ facing @ spin
        translation = ray * distance
        bits = 4 + 2
        outer = marker_mm * (1 + 2 * QUIET_ZONE_CELLS / bits)
        corners = camera.project(marker_corners_mm(outer) @ rotation.T + translation)
        if camera.in_view(corners, MARGIN_PX).all():
            side_px = float(np.mean(np.linalg.norm(np.roll(corners, 1, axis=0) - corners, axis=1))) / outer * marker_mm
            look = Look(noise_sd=float(rng.uniform(0, 4)), blur_px=float(rng.uniform(0, 1.0)),
                        gradient=float(rng.uniform(0, 0.4)), clutter=int(rng.integers(0, 7)))
            return {"marker": PlacedMarker(int(rng.integers(0, 50)), marker_mm, rotation, translation),
                    "look": look, "distance_mm": distance, "tilt_deg": tilt, "side_px": side_px}


def _facing(z_axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is ``z_axis`` (the marker's normal) and whose y column points up the image."""
    z = z_axis / np.linalg.norm(z_axis)
    x = np.cross(np.array([0.0, -1.0, 0.0]), z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def cases(seeds: tuple[int, ...], per_seed: int, camera: Camera) -> list[dict[str, Any]]:
    """The rendered images of ``seeds`` (each a case: image, truth, conditions)."""
    out = []
    jobs = [(seed, i) for seed in seeds for i in range(per_seed)]
    rngs = {seed: np.random.default_rng(seed) for seed in seeds}
    for seed, _ in _bar(jobs, "rendering"):
        case = random_case(camera, rngs[seed])
        case["image"] = render_markers(camera, [case["marker"]], DICTIONARY, case["look"], rng=rngs[seed])
        case["seed"] = seed
        out.append(case)
    return out


# --- the baseline ----------------------------------------------------------------------------------------------------
class Baseline:
    """OpenCV's sub-pixel corners and ``solvePnP`` ITERATIVE on them, no refinement: the textbook recipe."""

    def __init__(self, camera: Camera, marker_mm: float) -> None:
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self.detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), parameters)
        self.camera, self.marker_mm = camera, marker_mm

    def detect(self, image: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        corners, ids, _ = self.detector.detectMarkers(as_grey(image))
        out = []
        for c, marker_id in zip(corners, [] if ids is None else ids.ravel(), strict=True):
            ok, rvec, tvec = cv2.solvePnP(marker_corners_mm(self.marker_mm), c.reshape(4, 1, 2).astype(np.float64),
                                          self.camera.K, self.camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
            if ok:
                out.append((int(marker_id), cv2.Rodrigues(rvec)[0], tvec.ravel()))
        return out


# --- accuracy --------------------------------------------------------------------------------------------------------
Method = Callable[[np.ndarray, float], list[tuple[int, np.ndarray, np.ndarray]]]


def ours(camera: Camera) -> Method:
    def detect(image: np.ndarray, marker_mm: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
        return [(p.id, p.rotation, p.translation_mm) for p in detect_markers(image, camera, marker_mm, DICTIONARY)]
    return detect


def baseline(camera: Camera) -> Method:
    def detect(image: np.ndarray, marker_mm: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
        return Baseline(camera, marker_mm).detect(image)
    return detect


def errors(all_cases: list[dict[str, Any]], method: Method) -> list[dict[str, Any]]:
    """Per case: found or not, translation error (% of distance), rotation error (deg)."""
    rows = []
    for case in all_cases:
        marker = case["marker"]
        found = [p for p in method(case["image"], marker.marker_mm) if p[0] == marker.id]
        row = {"found": bool(found), "side_px": case["side_px"], "tilt_deg": case["tilt_deg"],
               "distance_mm": case["distance_mm"]}
        if found:
            _, rotation, translation = found[0]
            row["translation_percent"] = 100.0 * float(np.linalg.norm(translation - marker.translation_mm)) \
                / case["distance_mm"]
            row["rotation_deg"] = rotation_error_deg(rotation, marker.rotation)
        rows.append(row)
    return rows


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median, p95 and max of both errors, the detection rate and the share within the goal."""
    found = [r for r in rows if r["found"]]
    out: dict[str, Any] = {"images": len(rows), "detection_rate": _round(len(found) / max(len(rows), 1), 4)}
    for key in ("translation_percent", "rotation_deg"):
        values = np.array([r[key] for r in found])
        out[key] = ({"median": _round(np.median(values)), "p95": _round(np.percentile(values, 95)),
                     "max": _round(values.max())} if len(values) else None)
    within = [r for r in found if r["translation_percent"] <= GOAL_TRANSLATION_PERCENT
              and r["rotation_deg"] <= GOAL_ROTATION_DEG]
    out["within_goal_share_of_detected"] = _round(len(within) / max(len(found), 1), 4)
    return out


def breakdown(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary by the marker's side in the image and by its tilt."""
    by_side = {"side_under_40_px": lambda r: r["side_px"] < 40, "side_40_to_80_px": lambda r: 40 <= r["side_px"] < 80,
               "side_80_px_or_more": lambda r: r["side_px"] >= 80}
    by_tilt = {"tilt_0_to_15_deg": lambda r: r["tilt_deg"] < 15,
               "tilt_15_to_40_deg": lambda r: 15 <= r["tilt_deg"] < 40,
               "tilt_40_to_60_deg": lambda r: r["tilt_deg"] >= 40}
    out = {}
    for name, test in {**by_side, **by_tilt}.items():
        subset = [r for r in rows if test(r)]
        out[name] = summary(subset) if subset else None
    return out


def accuracy(all_cases: list[dict[str, Any]], camera: Camera) -> dict[str, Any]:
    mine = errors(_bar(all_cases, "accuracy (ours)"), ours(camera))
    plain = errors(_bar(all_cases, "accuracy (baseline)"), baseline(camera))
    return {"ours": {**summary(mine), "by": breakdown(mine)},
            "baseline_subpix_corners_solvepnp_iterative": {**summary(plain), "by": breakdown(plain)}}


# --- time per frame --------------------------------------------------------------------------------------------------
def time_per_frame(all_cases: list[dict[str, Any]], camera: Camera, repeats: int = 3) -> dict[str, Any]:
    """Median ms per image on one core: ours (`detect_markers`, as the CLI calls it) against the baseline, the two
    alternating image by image so a busy machine slows both alike."""
    mine, plain = [], []
    with one_core():
        detector_free = Detector(camera, 50.0, DICTIONARY)          # warm OpenCV up before timing
        detector_free.detect(all_cases[0]["image"])
        for case in _bar(all_cases * repeats, "time per frame"):
            size = case["marker"].marker_mm
            started = time.perf_counter()
            detect_markers(case["image"], camera, size, DICTIONARY)
            mine.append((time.perf_counter() - started) * 1000.0)
            started = time.perf_counter()
            Baseline(camera, size).detect(case["image"])
            plain.append((time.perf_counter() - started) * 1000.0)
    ours_ms, base_ms = float(np.median(mine)), float(np.median(plain))
    return {"image_px": [camera.width, camera.height], "frames": len(mine), "ours_ms_median": _round(ours_ms, 3),
            "baseline_ms_median": _round(base_ms, 3), "ours_over_baseline": _round(ours_ms / base_ms, 3)}


def run(seeds: tuple[int, ...] = REPORT_SEEDS, per_seed: int | None = None) -> dict[str, Any]:
    per_seed = per_seed or int(os.environ.get("MAGUPTA_ARUCO_IMAGES", str(IMAGES_PER_SEED)))
    started = time.perf_counter()
    camera = webcam()
    all_cases = cases(seeds, per_seed, camera)
    result = {"report_seeds": list(seeds), "tuning_seeds": f"{TUNING_SEEDS[0]}-{TUNING_SEEDS[-1]} (not reported)",
              "images_per_seed": per_seed,
              "goal": {"translation_percent_of_distance": GOAL_TRANSLATION_PERCENT, "rotation_deg": GOAL_ROTATION_DEG},
              "accuracy": accuracy(all_cases, camera),
              "time_per_frame": time_per_frame(all_cases[: min(len(all_cases), 40)], camera)}
    result["seconds"] = _round(time.perf_counter() - started, 1)
    return result


if __name__ == "__main__":
    import json
    seeds = TUNING_SEEDS if "--tuning" in sys.argv else REPORT_SEEDS
    print(json.dumps(run(seeds), indent=2))
