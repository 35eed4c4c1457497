"""MediaPipe Pose on images and video frames: 33 landmarks per person, in pixels and in metres.

`PoseDetector` wraps the legacy ``mediapipe.solutions.pose`` of mediapipe 0.10.14 (its "full" model,
``model_complexity=1``, ships inside the wheel: nothing is downloaded). ``mode="image"`` treats every call as a new
photograph (static image mode: the person detector runs each time); ``mode="video"`` tracks from frame to frame
(the detector runs only when the track is lost, landmarks are smoothed), for a webcam or a video file.

mediapipe is imported only when a detector is made: the library (and the game) work without it, and
`mediapipe_missing` says why it cannot be used and how to install it (``make mediapipe``: the wheel without its
dependencies, beside opencv-python-headless, since its own dependency opencv-contrib-python would clash with it).

A `Detection` holds, for the one person MediaPipe's legacy pose solution follows:

- ``image_px`` (33, 3): x, y in pixels of the image (OpenCV's: centre of the top-left pixel at 0, 0; y down) and
  MediaPipe's relative depth z in the same pixel scale (smaller is nearer the camera; the hips' middle is 0);
- ``visibility`` (33,): MediaPipe's visibility (how likely the landmark is in view and not occluded), used as the
  confidence 0..1;
- ``world_m`` (33, 3): metres, the origin at the middle of the hips, axes as the camera's (x right, y down, z away
  from the camera): place them in the lab with the camera's extrinsics and an anchor (see
  `input_plugins.devices.markerless.webcam`).

``detect_image(path)`` is ``python -m mocap.markerless detect``'s answer: one JSON object with the image size and,
per person, the 17 COCO keypoints (``nose``, ``left_eye``, ..., ``right_ankle``) as ``[x_px, y_px, confidence]``,
plus all 33 MediaPipe landmarks and the world landmarks.

>>> import numpy as np
>>> from mocap.markerless.joints import MEDIAPIPE_33
>>> image = np.tile(np.arange(33.0)[:, None], (1, 3)) * [10.0, 20.0, 0.0]       # made up: no mediapipe needed
>>> detection = Detection(640, 480, image, np.full(33, 0.9), np.zeros((33, 3)))
>>> person = detection.to_json()
>>> person["keypoints"]["left_wrist"], len(person["keypoints"]), len(person["landmarks"])
([150.0, 300.0, 0.9], 17, 33)
>>> positions, confidence = detection.canonical_image()
>>> positions.shape, float(confidence.max())
((27, 3), 0.9)
>>> detect_image("no/such/image.jpg")
Traceback (most recent call last):
...
mocap.markerless.mediapipe_pose.DetectError: no/such/image.jpg: no such file; fix: give the path of an image \
(jpg, png, ...)
"""
from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mocap.markerless.joints import COCO_17, MEDIAPIPE_33, from_mediapipe

MEDIAPIPE_VERSION = "0.10.14"
MODEL_COMPLEXITY = 1                 # the "full" model (0 lite, 2 heavy); the one the wheel bundles for all modes
INSTALL_HINT = ("install it beside opencv-python-headless: `make mediapipe` (pip install --no-deps "
                f"mediapipe=={MEDIAPIPE_VERSION} absl-py attrs flatbuffers 'protobuf>=4.25.3,<5'); its own dependency "
                "opencv-contrib-python would replace opencv-python-headless")
MODES = ("image", "video")
_COCO_FROM_MEDIAPIPE = [MEDIAPIPE_33.index(name) for name in COCO_17]    # COCO's 17 are MediaPipe names too


class DetectError(ValueError):
    """An image we cannot read or a detector we cannot make; the text names the file or setting and the fix."""


class MediapipeMissing(DetectError):
    """mediapipe is not installed (or is not the legacy solutions API this module needs)."""


def mediapipe_missing() -> str | None:
    """None when mediapipe's legacy pose solution can be used, else why not and how to install it (a sentence)."""
    try:
        _mediapipe()
    except MediapipeMissing as error:
        return str(error)
    return None


def _mediapipe() -> ModuleType:
    try:
        module = importlib.import_module("mediapipe")
    except ImportError as error:
        raise MediapipeMissing(f"mediapipe is not installed ({error}); fix: {INSTALL_HINT}") from None
    solutions = getattr(module, "solutions", None)
    if solutions is None or not hasattr(solutions, "pose"):
        version = getattr(module, "__version__", "?")
        raise MediapipeMissing(f"mediapipe {version} has no legacy solutions.pose; fix: {INSTALL_HINT}")
    return module


@dataclass
class Detection:
    """One person in one image (see the module docstring for the units and axes)."""
    width: int
    height: int
    image_px: np.ndarray              # (33, 3) x_px, y_px, z (relative depth, pixel scale)
    visibility: np.ndarray            # (33,) 0..1
    world_m: np.ndarray               # (33, 3) m, hips' middle at the origin, camera axes (x right, y down, z away)

    def canonical_image(self) -> tuple[np.ndarray, np.ndarray]:
        """The image landmarks in `mocap.markerless.joints.JOINTS` (J, 3) px, and their confidences (J,)."""
        return from_mediapipe(self.image_px, self.visibility)

    def canonical_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The world landmarks in canonical joints (J, 3) m (camera axes, hips' middle at 0), confidences (J,)."""
        return from_mediapipe(self.world_m, self.visibility)

    def to_json(self, digits: int = 2) -> dict[str, Any]:
        """The person as ``detect`` writes it: ``keypoints`` (COCO name: [x_px, y_px, confidence]),
        ``landmarks`` (MediaPipe name: [x_px, y_px, z_px, visibility]), ``world_landmarks_m`` (name: [x, y, z])."""
        def number(value: float, places: int) -> float:
            return round(float(value), places) + 0.0
        pairs = zip(COCO_17, _COCO_FROM_MEDIAPIPE, strict=True)
        keypoints = {name: [number(self.image_px[k, 0], digits), number(self.image_px[k, 1], digits),
                            number(self.visibility[k], 4)] for name, k in pairs}
        landmarks = {name: [number(v, digits) for v in self.image_px[k]] + [number(self.visibility[k], 4)]
                     for k, name in enumerate(MEDIAPIPE_33)}
        world = {name: [number(v, 4) for v in self.world_m[k]] for k, name in enumerate(MEDIAPIPE_33)}
        return {"keypoints": keypoints, "landmarks": landmarks, "world_landmarks_m": world}


class PoseDetector:
    """MediaPipe Pose (legacy solutions API, full model). Use as a context manager or call `close`.

    ``detect(image_bgr)`` takes an OpenCV image (H, W, 3) uint8 BGR (grey and BGRA are converted) and returns a
    `Detection`, or None when nobody is found."""

    def __init__(self, mode: str = "image", model_complexity: int = MODEL_COMPLEXITY,
                 min_detection_confidence: float = 0.5, min_tracking_confidence: float = 0.5) -> None:
        if mode not in MODES:
            raise DetectError(f"PoseDetector: mode {mode!r}; fix: give 'image' (photographs, each on its own) or "
                              "'video' (frames of one stream, tracked)")
        if model_complexity not in (0, 1, 2):
            raise DetectError(f"PoseDetector: model_complexity {model_complexity!r}; fix: give 0 (lite), 1 (full) "
                              "or 2 (heavy)")
        for name, value in (("min_detection_confidence", min_detection_confidence),
                            ("min_tracking_confidence", min_tracking_confidence)):
            if not 0.0 <= float(value) <= 1.0:
                raise DetectError(f"PoseDetector: {name} {value!r}; fix: give a value from 0 to 1 (e.g. 0.5)")
        mediapipe = _mediapipe()
        self.mode = mode
        self.frames = 0
        self._pose: Any = mediapipe.solutions.pose.Pose(
            static_image_mode=mode == "image", model_complexity=model_complexity, smooth_landmarks=mode == "video",
            enable_segmentation=False, min_detection_confidence=float(min_detection_confidence),
            min_tracking_confidence=float(min_tracking_confidence))

    def __enter__(self) -> PoseDetector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        pose, self._pose = self._pose, None
        if pose is not None:
            pose.close()

    def detect(self, image_bgr: np.ndarray) -> Detection | None:
        if self._pose is None:
            raise DetectError("PoseDetector: used after close(); fix: make a new detector")
        rgb = _rgb(np.asarray(image_bgr))
        height, width = rgb.shape[:2]
        with warnings.catch_warnings():
            # mediapipe 0.10.14 calls protobuf 4's deprecated GetPrototype on every frame: noise, not a problem
            warnings.filterwarnings("ignore", message=".*GetPrototype", category=UserWarning)
            result = self._pose.process(rgb)
        self.frames += 1
        if result.pose_landmarks is None:
            return None
        landmarks = result.pose_landmarks.landmark
        image = np.array([[p.x * width, p.y * height, p.z * width] for p in landmarks], dtype=float)
        visibility = np.clip(np.array([p.visibility for p in landmarks], dtype=float), 0.0, 1.0)
        world = np.full((len(MEDIAPIPE_33), 3), np.nan)
        if result.pose_world_landmarks is not None:
            world = np.array([[p.x, p.y, p.z] for p in result.pose_world_landmarks.landmark], dtype=float)
        return Detection(int(width), int(height), image, visibility, world)


def _rgb(image: np.ndarray) -> np.ndarray:
    import cv2
    if image.dtype != np.uint8:
        raise DetectError(f"image: {image.dtype} pixels; fix: give 8-bit images (uint8), as cv2.imread reads them")
    if image.ndim == 2:
        return np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_GRAY2RGB))
    if image.ndim == 3 and image.shape[2] == 4:
        return np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_BGRA2RGB))
    if image.ndim == 3 and image.shape[2] == 3:
        return np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    raise DetectError(f"image: shape {image.shape}; fix: give an (H, W, 3) BGR, (H, W, 4) BGRA or (H, W) grey image")


def load_image(path: Path | str) -> np.ndarray:
    """An image file as OpenCV's BGR array; `DetectError` naming the file when it is missing or does not decode."""
    import cv2
    path = Path(path)
    if not path.is_file():
        raise DetectError(f"{path}: no such file; fix: give the path of an image (jpg, png, ...)")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DetectError(f"{path}: not an image OpenCV can decode; fix: give a jpg, png, bmp or tiff file")
    return np.asarray(image)


def detect_image(path: Path | str, detector: PoseDetector | None = None) -> dict[str, Any]:
    """``{"width", "height", "people": [{"keypoints": {COCO name: [x_px, y_px, conf]}, "landmarks": ...,
    "world_landmarks_m": ...}], "model": ...}`` for one image (``people`` is empty when nobody is found)."""
    image = load_image(path)
    if detector is None:
        with PoseDetector("image") as own:
            found = own.detect(image)
    else:
        found = detector.detect(image)
    height, width = image.shape[:2]
    return {"image": str(path), "width": int(width), "height": int(height),
            "model": f"mediapipe {_version()} solutions.pose (model_complexity={MODEL_COMPLEXITY}, full)",
            "people": [] if found is None else [found.to_json()]}


def _version() -> str:
    try:
        return str(_mediapipe().__version__)
    except (MediapipeMissing, AttributeError):
        return "?"
