"""MediaPipe Pose through `mocap.markerless.mediapipe_pose`: MediaPipe's own expected landmarks reproduced on its
sample image (../shared/data/images), the detect JSON, and clear errors."""
import json
from pathlib import Path

import numpy as np
import pytest

from mocap.markerless.joints import COCO_17, INDEX, MEDIAPIPE_33
from mocap.markerless.mediapipe_pose import (
    DetectError,
    PoseDetector,
    detect_image,
    load_image,
    mediapipe_missing,
)

IMAGES = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "images"
SAMPLE = IMAGES / "mediapipe_samples_pose_test_image.jpg"
EXPECTED = IMAGES / "mediapipe_samples_pose_test_image_expected_landmarks.json"
MISSING = mediapipe_missing()
needs_mediapipe = pytest.mark.skipif(MISSING is not None, reason=f"mediapipe unavailable: {MISSING}")
needs_images = pytest.mark.skipif(not (SAMPLE.is_file() and EXPECTED.is_file()),
                                  reason=f"the shared test images are absent ({IMAGES})")
TOLERANCE = 0.005            # the goal: median landmark error, normalised image coordinates


@pytest.fixture(scope="module")
def sample_result():
    return detect_image(SAMPLE)


@needs_mediapipe
@needs_images
def test_expected_landmarks_reproduced(sample_result):
    expected = np.array(json.loads(EXPECTED.read_text())["models"]["pose_landmarker_full"], dtype=float)
    (person,) = sample_result["people"]
    width, height = sample_result["width"], sample_result["height"]
    assert (width, height) == (960, 640)
    found = np.array([person["landmarks"][name][:2] for name in MEDIAPIPE_33]) / [width, height]
    error = np.linalg.norm(found - expected[:, :2], axis=1)
    assert np.median(error) <= TOLERANCE, f"median {np.median(error):.4f}"
    # The body (shoulders to ankles) is where the game looks; it is as close as the face.
    body = [MEDIAPIPE_33.index(n) for n in MEDIAPIPE_33 if n.split("_")[-1] in ("shoulder", "elbow", "wrist", "hip",
                                                                                 "knee", "ankle")]
    assert np.median(error[body]) <= TOLERANCE


@needs_mediapipe
@needs_images
def test_detect_json_has_the_coco_keypoints(sample_result):
    (person,) = sample_result["people"]
    assert list(person["keypoints"]) == list(COCO_17)
    for name, (x, y, confidence) in person["keypoints"].items():
        assert 0 <= x < 960 and 0 <= y < 640, name
        assert 0.0 <= confidence <= 1.0
    assert person["keypoints"]["nose"][1] < person["keypoints"]["left_hip"][1]       # y down: the head above
    json.dumps(sample_result)                                                        # plain numbers only


@needs_mediapipe
@needs_images
def test_world_landmarks_are_metres_in_camera_axes():
    with PoseDetector("image") as detector:
        detection = detector.detect(load_image(SAMPLE))
    assert detection is not None
    world, confidence = detection.canonical_world()
    assert np.linalg.norm(world[INDEX["pelvis"]]) < 0.02                             # the hips' middle is the origin
    shoulders = np.linalg.norm(world[INDEX["shoulder_l"]] - world[INDEX["shoulder_r"]])
    assert 0.25 < shoulders < 0.5                                                    # an adult's, in metres
    assert world[INDEX["nose"], 1] < world[INDEX["pelvis"], 1] - 0.3                 # y down
    assert world[INDEX["shoulder_l"], 0] > world[INDEX["shoulder_r"], 0]             # facing the camera: left is +x
    assert confidence[INDEX["nose"]] > 0.9


@needs_mediapipe
def test_nobody_in_a_blank_image():
    with PoseDetector("video") as detector:
        assert detector.detect(np.full((240, 320, 3), 128, np.uint8)) is None
        assert detector.detect(np.zeros((240, 320), np.uint8)) is None               # grey is accepted
        with pytest.raises(DetectError, match="uint8"):
            detector.detect(np.zeros((24, 32, 3), np.float32))
    with pytest.raises(DetectError, match="after close"):
        detector.detect(np.zeros((24, 32, 3), np.uint8))


@needs_mediapipe
def test_bad_settings_are_named():
    with pytest.raises(DetectError, match="mode 'movie'"):
        PoseDetector("movie")
    with pytest.raises(DetectError, match="min_detection_confidence"):
        PoseDetector("image", min_detection_confidence=2.0)


def test_bad_files_are_named(tmp_path):
    with pytest.raises(DetectError, match="no such file"):
        detect_image(tmp_path / "none.jpg")
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"not a jpeg")
    with pytest.raises(DetectError, match=r"broken.jpg: not an image OpenCV can decode; fix"):
        detect_image(broken)


def test_missing_mediapipe_says_how_to_install(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_mediapipe(name, *args, **kwargs):
        if name == "mediapipe" or name.startswith("mediapipe."):
            raise ImportError("No module named 'mediapipe'")
        return real_import(name, *args, **kwargs)

    import sys
    monkeypatch.delitem(sys.modules, "mediapipe", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_mediapipe)
    reason = mediapipe_missing()
    assert reason is not None and "pip install --no-deps mediapipe==0.10.14" in reason
    with pytest.raises(DetectError, match="opencv-python-headless"):
        PoseDetector("image")
