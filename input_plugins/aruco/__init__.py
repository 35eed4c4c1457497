"""Desktop AR with ArUco markers (the reference's ARToolKit, 6.6.1, on OpenCV's aruco): detection and pose,
synthetic images, ChArUco calibration, and ``python -m input_plugins.aruco detect|calibrate|render``.

- `markers`: the dictionaries, a marker's frame and corners, `MarkerPose`, poses as bus signals;
- `detect`: `detect_markers(image, camera, marker_mm)` and the reusable `Detector`;
- `render`: images of markers (or any flat texture) at known poses through a camera, with blur, noise, light;
- `charuco`: a folder of ChArUco board images to a camera file (K, dist) with its RMS reprojection error.

The live node is ``aruco_markers`` (`input_plugins.devices.aruco.source`); docs/aruco.md is the guide.
"""
from input_plugins.aruco.detect import Detector, detect_markers
from input_plugins.aruco.markers import ArucoError, MarkerPose

__all__ = ["ArucoError", "Detector", "MarkerPose", "detect_markers"]
