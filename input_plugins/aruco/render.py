"""Synthetic camera images of ArUco markers (and ChArUco boards) at known poses: the ground truth for the tests,
the benchmark and the simulated ``aruco_markers`` source.

Each marker's bitmap (``cv2.aruco.generateImageMarker``) with its white quiet zone is a flat texture; its corners go
through the camera (R, t, then K) and ``cv2.warpPerspective`` pastes it into an ideal pinhole image rendered
``supersample`` times finer than the camera's. The lens distortion is then applied exactly (each distorted pixel
looks up where its ray falls in the ideal image), the image is averaged down to the camera's pixels, and the
optional blur, lighting gradient and sensor noise are added in that order, as a real camera's optics and sensor do.

>>> import numpy as np
>>> from mocap.optical.cameras import Camera
>>> camera = Camera("webcam", 640, 480, K=[[600.0, 0, 319.5], [0, 600, 239.5], [0, 0, 1]], dist=[0, 0, 0, 0, 0],
...                 R=np.eye(3), t=np.zeros(3))
>>> facing = np.diag([1.0, -1.0, -1.0])          # the marker's z towards the camera: front on
>>> image = render_markers(camera, [PlacedMarker(7, 100.0, facing, np.array([0.0, 0.0, 600.0]))])
>>> image.shape, image.dtype.name
((480, 640, 3), 'uint8')
>>> int(image[240, 320, 0]) < 60 or int(image[240, 320, 0]) > 200     # black or white bits, nothing grey
True
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from input_plugins.aruco.markers import DEFAULT_DICTIONARY, ArucoError, dictionary_of, dictionary_size
from mocap.optical.cameras import Camera

CELL_PX = 24                  # texture pixels per marker bit: 144 px for a 4×4 marker with its border
QUIET_ZONE_CELLS = 1.0        # white margin around every marker, in bits (the printed sheet around it)
MIN_DEPTH_MM = 1.0            # a texture corner nearer the camera's plane than this cannot be rendered


@dataclass(frozen=True)
class PlacedMarker:
    """A marker in the scene: ``x_cam = rotation @ x_marker + translation_mm`` (the marker's frame is
    `input_plugins.aruco.markers`'s: centre, x right, y up, z out of the paper)."""
    id: int
    marker_mm: float
    rotation: np.ndarray
    translation_mm: np.ndarray


@dataclass(frozen=True)
class Look:
    """How the image is spoilt. The defaults: a clean, sharp, noiseless image through the camera's own lens."""
    background: float = 140.0     # grey level of the table around the markers
    blur_px: float = 0.0          # Gaussian blur, SD in camera pixels (focus, motion)
    noise_sd: float = 0.0         # sensor noise, grey levels SD
    gradient: float = 0.0         # lighting: the darkest corner is this fraction darker than the brightest
    clutter: int = 0              # dark and light rectangles on the background (things on the table)
    distortion: bool = True       # apply the camera's ``dist`` (False: an ideal pinhole whatever the file says)
    supersample: int = 3          # ideal pixels per camera pixel, each way (anti-aliasing)
    tint: tuple[float, float, float] = field(default=(0.92, 1.0, 1.06))     # B, G, R gains: a warm light


def render_markers(camera: Camera, markers: list[PlacedMarker], dictionary: str = DEFAULT_DICTIONARY,
                   look: Look = Look(), rng: np.random.Generator | None = None, colour: bool = True) -> np.ndarray:
    """The camera's image of ``markers``: (H, W, 3) uint8 BGR, or (H, W) grey with ``colour=False``."""
    rng = rng if rng is not None else np.random.default_rng(0)
    canvas = _Canvas(camera, look, rng)
    bits = dictionary_of(dictionary)
    size = dictionary_size(bits)
    for marker in markers:
        if not 0 <= int(marker.id) < size:
            raise ArucoError(f"render: marker id {marker.id} is not in {dictionary} (ids 0-{size - 1}); "
                             "fix: give an id of that dictionary")
        texture, to_object = marker_texture(bits, int(marker.id), float(marker.marker_mm))
        canvas.paste(texture, to_object, marker.rotation, marker.translation_mm)
    return canvas.finish(colour)


def render_planar(camera: Camera, texture: np.ndarray, to_object: np.ndarray, rotation: np.ndarray,
                  translation_mm: np.ndarray, look: Look = Look(), rng: np.random.Generator | None = None,
                  colour: bool = True) -> np.ndarray:
    """Any flat texture (e.g. a ChArUco board's image): ``to_object`` (3×3) maps texture pixel centres
    ``(u, v, 1)`` to its plane's ``(x, y, 1)`` mm, and the plane (z = 0) goes into the camera by R, t."""
    canvas = _Canvas(camera, look, rng if rng is not None else np.random.default_rng(0))
    canvas.paste(texture, to_object, rotation, translation_mm)
    return canvas.finish(colour)


def marker_texture(dictionary: cv2.aruco.Dictionary, marker_id: int, marker_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """A marker's bitmap inside its quiet zone (uint8), and the 3×3 map from its pixel centres to the marker's
    frame (mm): x right, y up, the marker's centre at the origin."""
    return _texture(dictionary, marker_id), _marker_to_object(dictionary, marker_mm)


def _texture(dictionary: cv2.aruco.Dictionary, marker_id: int) -> np.ndarray:
    cells = int(dictionary.markerSize) + 2
    bitmap = cv2.aruco.generateImageMarker(dictionary, marker_id, cells * CELL_PX, borderBits=1)
    quiet = int(round(QUIET_ZONE_CELLS * CELL_PX))
    return np.asarray(cv2.copyMakeBorder(bitmap, quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT, value=255))


def _marker_to_object(dictionary: cv2.aruco.Dictionary, marker_mm: float) -> np.ndarray:
    cells = int(dictionary.markerSize) + 2
    side_px = cells * CELL_PX
    quiet = int(round(QUIET_ZONE_CELLS * CELL_PX))
    mm_per_px = marker_mm / side_px
    # Pixel centre u sits at (u + 0.5) px from the texture's left edge; the marker's left edge is `quiet` px in.
    offset = (quiet - 0.5) * mm_per_px + marker_mm / 2.0
    return np.array([[mm_per_px, 0.0, -offset], [0.0, -mm_per_px, offset], [0.0, 0.0, 1.0]])


def faces_camera(rotation: np.ndarray, translation_mm: np.ndarray) -> bool:
    """True if the printed side (+z out of the marker, OpenCV's convention) faces the camera at the origin.

    >>> faces_camera(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 600.0]))    # turned towards the camera
    True
    >>> faces_camera(np.eye(3), np.array([0.0, 0.0, 600.0]))                      # its back to the camera
    False
    """
    return float(np.asarray(rotation, dtype=float)[:, 2] @ np.asarray(translation_mm, dtype=float).reshape(3)) < 0.0


class _Canvas:
    """The ideal (undistorted, supersampled) image being painted, and how it becomes the camera's image."""

    def __init__(self, camera: Camera, look: Look, rng: np.random.Generator) -> None:
        import cv2
        self.cv2, self.camera, self.look, self.rng = cv2, camera, look, rng
        s = self.s = max(1, int(look.supersample))
        distorted = look.distortion and bool(np.any(camera.dist))
        # The ideal image's extent in camera pixels: the camera's frame, or where its distorted frame's rays land.
        if distorted:
            u0, v0, u1, v1 = _ideal_bounds(_camera_key(camera))
        else:
            u0, v0, u1, v1 = -0.5, -0.5, camera.width - 0.5, camera.height - 0.5
        # High-res pixel u_h <-> camera pixel u: u = (u_h + 0.5) / s - 0.5 + u0 + 0.5.
        self.origin = (u0 + 0.5, v0 + 0.5)
        self.shape = (int(np.ceil((v1 - v0) * s)), int(np.ceil((u1 - u0) * s)))
        self.to_canvas = np.array([[s, 0.0, s * (0.5 - self.origin[0]) - 0.5],
                                   [0.0, s, s * (0.5 - self.origin[1]) - 0.5], [0.0, 0.0, 1.0]])
        self.image = np.full(self.shape, float(look.background), dtype=np.float32)
        self.distorted = distorted
        if look.clutter:
            self._clutter(look.clutter)

    def _clutter(self, count: int) -> None:
        h, w = self.shape
        for _ in range(count):
            x0, y0 = int(self.rng.integers(0, w)), int(self.rng.integers(0, h))
            x1 = x0 + int(self.rng.integers(w // 40 + 1, w // 6 + 2))
            y1 = y0 + int(self.rng.integers(h // 40 + 1, h // 6 + 2))
            grey = float(self.rng.choice([30.0, 230.0])) + float(self.rng.normal(0, 10))
            self.image[y0:y1, x0:x1] = grey

    def paste(self, texture: np.ndarray, to_object: np.ndarray, rotation: np.ndarray,
              translation_mm: np.ndarray) -> None:
        cv2 = self.cv2
        R, t = np.asarray(rotation, dtype=float), np.asarray(translation_mm, dtype=float).reshape(3)
        plane = np.column_stack([R[:, 0], R[:, 1], t]) @ np.asarray(to_object, dtype=float)   # (u, v, 1) -> cam mm
        h, w = texture.shape[:2]
        corners = np.array([[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]])
        depth = (plane @ corners.T)[2]
        if np.any(depth < MIN_DEPTH_MM):
            raise ArucoError(f"render: a texture reaches behind the camera (depth {depth.min():.1f} mm); "
                             "fix: place it in front of the camera (z > 0)")
        homography = self.to_canvas @ self.camera.K @ plane
        if np.linalg.det(homography) <= 0.0:
            return      # its back to the camera (the texture would come out mirrored): a sheet's back shows nothing
        quad = corners @ homography.T
        quad = quad[:, :2] / quad[:, 2:]
        x0, y0 = np.floor(quad.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + 3
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, self.shape[1]), min(y1, self.shape[0])
        if x1 <= x0 or y1 <= y0:
            return                                             # entirely outside the picture
        shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ homography
        size = (int(x1 - x0), int(y1 - y0))
        paint = cv2.warpPerspective(texture.astype(np.float32), shift, size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        cover = cv2.warpPerspective(np.ones((h, w), np.float32), shift, size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        region = self.image[y0:y1, x0:x1]
        region[:] = region * (1.0 - cover) + paint

    def finish(self, colour: bool) -> np.ndarray:
        cv2, look, camera, s = self.cv2, self.look, self.camera, self.s
        if self.distorted:
            map_x, map_y = _canvas_map(_camera_key(camera), s)
            image = cv2.remap(self.image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        else:
            image = self.image[: camera.height * s, : camera.width * s]
        if s > 1:
            image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
        if look.blur_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), float(look.blur_px))
        if look.gradient > 0:
            angle = float(self.rng.uniform(0, 2 * np.pi))
            v, u = np.mgrid[0: camera.height, 0: camera.width].astype(np.float32)
            ramp = np.cos(angle) * u / camera.width + np.sin(angle) * v / camera.height
            ramp = (ramp - ramp.min()) / max(float(np.ptp(ramp)), 1e-9)
            image = image * (1.0 - float(look.gradient) * (1.0 - ramp))
        if colour:
            image = image[:, :, None] * np.asarray(look.tint, dtype=np.float32)
        if look.noise_sd > 0:
            image = image + float(look.noise_sd) * self.rng.standard_normal(image.shape, dtype=np.float32)
        return np.asarray(np.clip(np.rint(image), 0, 255).astype(np.uint8))


# --- the lens, computed once per camera ------------------------------------------------------------------------------
_CameraKey = tuple[int, int, tuple[float, ...], tuple[float, ...]]


def _camera_key(camera: Camera) -> _CameraKey:
    return (camera.width, camera.height, tuple(camera.K.ravel().tolist()), tuple(camera.dist.tolist()))


def _camera_of(key: _CameraKey) -> Camera:
    width, height, k, dist = key
    return Camera("render", width, height, np.array(k).reshape(3, 3), np.array(dist), np.eye(3), np.zeros(3))


@lru_cache(maxsize=8)
def _undistorted_grid(key: _CameraKey) -> tuple[np.ndarray, np.ndarray]:
    """For every camera pixel (distorted), where its ray falls in the ideal pinhole image (camera pixels)."""
    camera = _camera_of(key)
    v, u = np.mgrid[0: camera.height, 0: camera.width].astype(float)
    ideal = camera.undistort_px(np.stack([u.ravel(), v.ravel()], axis=1))
    return ideal[:, 0].reshape(u.shape), ideal[:, 1].reshape(u.shape)


@lru_cache(maxsize=8)
def _ideal_bounds(key: _CameraKey) -> tuple[float, float, float, float]:
    """The ideal image's extent (camera pixels, edges) that the distorted frame sees, a pixel of margin added;
    at most the frame's size again on every side (a wild lens model must not ask for a huge canvas)."""
    ideal_u, ideal_v = _undistorted_grid(key)
    width, height = key[0], key[1]
    finite = np.isfinite(ideal_u) & np.isfinite(ideal_v)
    u0 = max(float(ideal_u[finite].min()) - 1.5, -width)
    v0 = max(float(ideal_v[finite].min()) - 1.5, -height)
    u1 = min(float(ideal_u[finite].max()) + 1.5, 2.0 * width)
    v1 = min(float(ideal_v[finite].max()) + 1.5, 2.0 * height)
    return u0, v0, u1, v1


@lru_cache(maxsize=8)
def _distortion_map(key: _CameraKey, s: int) -> tuple[np.ndarray, np.ndarray]:
    """`_undistorted_grid` at ``s`` × the camera's resolution. The lens is smooth, so the exact map at camera pixels
    resized bilinearly (cv2.resize shares our pixel-centre convention) is within 1e-4 px of the exact one."""
    import cv2
    ideal_u, ideal_v = _undistorted_grid(key)
    if s == 1:
        return ideal_u, ideal_v
    size = (key[0] * s, key[1] * s)
    return (cv2.resize(ideal_u, size, interpolation=cv2.INTER_LINEAR),
            cv2.resize(ideal_v, size, interpolation=cv2.INTER_LINEAR))


@lru_cache(maxsize=8)
def _canvas_map(key: _CameraKey, s: int) -> tuple[np.ndarray, np.ndarray]:
    """`_distortion_map` in the high-res pixels of the ideal canvas (`_Canvas`: its origin from `_ideal_bounds`),
    as float32 for ``cv2.remap``."""
    map_x, map_y = _distortion_map(key, s)
    u0, v0, _, _ = _ideal_bounds(key)
    origin_u, origin_v = u0 + 0.5, v0 + 0.5
    return (((map_x - origin_u + 0.5) * s - 0.5).astype(np.float32),
            ((map_y - origin_v + 0.5) * s - 0.5).astype(np.float32))
