"""Desktop AR: the webcam's image behind the game's 3D scene, registered to the ArUco marker on the table.

The ArUco source publishes ``aruco.frame`` (``{"image": (H, W, 3) uint8 BGR, "K": 3×3, "dist": [...], "frame": n}``)
and, while it sees the table marker, ``aruco.camera_from_table`` (4×4, table mm → camera mm, OpenCV camera axes: x
right, y down, z forward). Each frame `ARView.update` draws the image, undistorted, on a card in a display region
drawn before the 3D scene, gives the game's camera a pinhole lens made from K and places the camera so the world
origin is the table marker: the marker's plane is z = 0, +z out of the marker, metres (the marker's x and y axes)::

    ar = ARView.from_base(base, bus, notify=notices.post)   # or ARView(bus, camera=, cam=, window=, render=)
    ar = ARView.from_base(base, bus, miniature_scale=1.0, pivot=None, diorama_size_m=None)   # life-size
    ...
    ar.update()          # every frame, after the scene placed the camera (AR overrides it while active)
    ar.state             # "inactive" | "tracking" | "marker_lost"
    ar.close()           # the camera's lens and transform back, the card gone

States: no fresh ``aruco.frame`` → ``inactive``: nothing of the AR view is drawn and the camera is the scene's own.
Frames going on without the table pose for longer than ``hold_pose_s`` (frame time minus pose time) →
``marker_lost``: the image is shown without the 3D overlay (a 3D scene drawn at a stale pose would float beside the
table) and ``notice`` says so. A slow webcam still tracks if each frame sees the marker. A malformed frame
or pose (wrong dtype or shape, a NaN) is ignored and counted in ``stats``; it never raises.

**The miniature.** The game's scenes are life-sized (an island hundreds of metres across, a cliff, a 1.8 m avatar);
drawn life-size about an 8 cm marker they would fill the view. So while AR tracks, the world is shown as a diorama
standing on the table: ``miniature_scale`` table metres per world metre (default 1:40, `MINIATURE_SCALE`), the
``pivot`` on the marker, the world's axes along the marker's. The default pivot follows the play as the scene's camera
does: `LEAD_M` ahead of the avatar along the scene camera's heading (the scene's camera frames the way ahead, so
does the diorama), at the height of the avatar's feet (the ground it stands on is the table's plane; lower ground,
down to `DIORAMA_BELOW_M`, shows below the table), or without an avatar the world's z = 0 `FOCUS_DISTANCE_M` ahead
of the scene's camera. Nothing in the scene graph is scaled: the camera is put where it would
be in the world scaled down about the pivot (the table pose with its position divided by s, from the pivot, the same
orientation, the lens from K), which is the same picture; the lens's near and far planes (`NEAR_M`,
`FAR_M`, table metres) are divided by s. The diorama is cut to
a box on the table (``diorama_size_m`` square, ``diorama_height_m`` high), so the sea and the terrain beyond it do
not cover the webcam's image: a depth-only pass (`MASK_SORT`, before the scene) writes the nearest depth outside
the box's outline and the depth of its far side inside it, and the scene's own depth test then keeps only what lies
in front of the box's far side (works on any renderer, the software one included, unlike clip planes).

The image keeps its aspect: when the window's differs, the card is letterboxed (black bars) and the lens's film is
the whole window in image pixels, so the 3D scene lines up with the image inside the bars (and goes on into them).
The lens distortion is undone by the card itself, a mesh whose texture coordinates follow OpenCV's distortion model
(`undistortion_mesh`), so a new frame costs one copy into the texture; an unchanged frame costs nothing. The source
publishes a fresh dict and image per frame and never writes into one it has published (the game thread reads it).
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from panda3d.core import (
    Camera,
    CardMaker,
    ColorWriteAttrib,
    CullFaceAttrib,
    Geom,
    GeomNode,
    GeomTriangles,
    GeomVertexData,
    GeomVertexFormat,
    LMatrix4f,
    NodePath,
    OrthographicLens,
    PerspectiveLens,
    SamplerState,
    Texture,
)

log = logging.getLogger(__name__)

FRAME_SIGNAL = "aruco.frame"
POSE_SIGNAL = "aruco.camera_from_table"
FRAME_TIMEOUT_S = 1.0      # no new image for this long: the webcam is gone, the scene draws as without AR
HOLD_POSE_S = 0.5          # the table marker unseen for this long: the 3D overlay is hidden
NEAR_M, FAR_M = 0.01, 100.0   # table metres: the hand may come within centimetres of the webcam
BACKGROUND_SORT = -100     # before the game's 3D display region (sort 0) and its 2D one (sort 10)
DIST_LENGTHS = (0, 4, 5, 8, 12, 14)   # the distortion vector lengths OpenCV accepts
MESH_STEP_PX = 16.0        # the undistortion mesh's grid: < 0.1 px from the exact remap for a wide-angle webcam
MASK_SORT = -50           # the diorama's depth-only pass: after the webcam image, before the 3D scene
#: Table metres per world metre: 1:50 puts the 15 m about the avatar (a mini-game's whole stage, seen by its camera
#: from 5-9 m behind the avatar; the island's next symbol) on the 30 cm square of table a desk webcam 60 cm away
#: sees in front of and beside the marker; the avatar stands 3.6 cm tall, a 20 m cliff 40 cm.
MINIATURE_SCALE = 1 / 50
DIORAMA_SIZE_M = 0.3      # the square of table the diorama stands on (table metres; None: not cut)
DIORAMA_HEIGHT_M = 0.6    # how high above the table the diorama is kept (table metres)
DIORAMA_BELOW_M = 0.15    # and below it (7.5 m of world): the island's slopes below the avatar, the ship's sea
LEAD_M = 4.0              # the diorama's centre this far ahead of the avatar, along the scene camera's heading
FOCUS_DISTANCE_M = 6.0    # without an avatar: the ground this far ahead of the scene's camera is the pivot
AVATAR_NODE = "avatar"    # game.avatar.Avatar's root: the default pivot stands there
MARKER_LOST_NOTICE = "AR: table marker not seen; the 3D scene returns when the webcam sees it again"

#: OpenCV camera axes (x right, y down, z forward) → Panda3D camera axes (x right, y forward, z up).
_CV_TO_PANDA = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def camera_pose_in_table(camera_from_table_mm: np.ndarray) -> np.ndarray:
    """The Panda3D camera's 4×4 local→world matrix (column vectors, metres) from the table→camera transform (mm).

    A table point p (m) is seen by the camera at R p + t; the Panda3D camera's own axes are the OpenCV ones turned
    (y forward, z up), so its rotation in the world is Rᵀ Cᵀ and its position −Rᵀ t.

    >>> pose = camera_pose_in_table(np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 500], [0, 0, 0, 1.0]]))
    >>> pose[:3, 3].round(3).tolist()          # 0.5 m above the marker, looking straight down at it
    [0.0, 0.0, 0.5]
    """
    rotation, translation_m = camera_from_table_mm[:3, :3], camera_from_table_mm[:3, 3] / 1000.0
    pose = np.eye(4)
    pose[:3, :3] = rotation.T @ _CV_TO_PANDA.T
    pose[:3, 3] = -rotation.T @ translation_m
    return pose


def diorama_camera_pose(camera_from_table_mm: np.ndarray, scale: float = 1.0,
                        pivot_m: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The camera's 4×4 local→world matrix when the world is shown at ``scale`` with ``pivot_m`` on the marker.

    A world point w is drawn at the table point s (w − pivot); the camera seeing that is the table pose's, its
    position divided by s and shifted to the pivot, its orientation unchanged (the view of a world scaled about the
    pivot, without scaling anything: a pinhole's picture does not change when everything, camera included, is
    scaled about a point).

    >>> top_down = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 500], [0, 0, 0, 1.0]])
    >>> diorama_camera_pose(top_down, 1 / 40, (3.0, 4.0, 1.0))[:3, 3].round(3).tolist()   # 0.5 m × 40 above it
    [3.0, 4.0, 21.0]
    """
    if not scale > 0:
        raise ValueError(f"miniature scale {scale!r}: must be > 0 (table metres per world metre)")
    pose = camera_pose_in_table(camera_from_table_mm)
    pose[:3, 3] = np.asarray(pivot_m, dtype=np.float64) + pose[:3, 3] / scale
    return pose


def to_panda_matrix(pose: np.ndarray) -> LMatrix4f:
    """A column-vector 4×4 as Panda3D's row-vector LMatrix4f (its transpose)."""
    return LMatrix4f(*(float(v) for v in pose.T.reshape(-1)))


def letterbox(image_size: tuple[int, int], window_size: tuple[int, int]) -> tuple[float, float, float]:
    """(scale, x0, y0): the image drawn ``scale`` window pixels per image pixel, its top-left corner at (x0, y0)
    window pixels from the window's top-left, centred, whole image visible.

    >>> letterbox((640, 480), (800, 450))      # a 4:3 image in a 16:9 window: bars left and right
    (0.9375, 100.0, 0.0)
    """
    (width, height), (win_w, win_h) = image_size, window_size
    scale = min(win_w / width, win_h / height)
    return scale, (win_w - width * scale) / 2, (win_h - height * scale) / 2


def pinhole_lens(K: np.ndarray, image_size: tuple[int, int], window_size: tuple[int, int],
                 near_m: float = NEAR_M, far_m: float = FAR_M) -> PerspectiveLens:
    """A Panda3D lens that maps the camera's view onto the window as the letterboxed image does.

    Film units are image pixels along x: the film is the whole window measured in image pixels, the focal length
    fx, the film height scaled by fx/fy for non-square pixels, and the film offset puts the optical axis at the
    principal point (OpenCV's pixel centres are at integers, so the image spans -0.5 .. W-0.5).
    """
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    (width, height), (win_w, win_h) = image_size, window_size
    scale, _, _ = letterbox(image_size, window_size)
    lens = PerspectiveLens()
    lens.setFilmSize(win_w / scale, win_h / scale * fx / fy)
    lens.setFocalLength(fx)
    lens.setFilmOffset(width / 2 - cx - 0.5, (cy + 0.5 - height / 2) * fx / fy)
    lens.setNearFar(near_m, far_m)
    return lens


def undistortion_mesh(K: np.ndarray, dist: np.ndarray, size: tuple[int, int], step_px: float = MESH_STEP_PX
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The undistortion as a mesh: (corners (N, 2), sources (N, 2), triangles (M, 3)).

    ``corners`` is a regular grid over the pinhole image (pixels, OpenCV centres: -0.5 .. W-0.5), ``sources`` where
    each grid point's ray lands in the distorted webcam image. A card with these positions and these texture
    coordinates draws the undistorted image with the renderer's own interpolation, for the cost of a copy per frame
    (cv2.remap costs 4 ms per 640×480 frame, 11 ms per 1280×720 here); between grid points the error is below
    0.1 px for a strong wide-angle distortion at 16 px. Without distortion the mesh is one quad.

    >>> corners, sources, triangles = undistortion_mesh(np.diag([500.0, 500, 1]), np.zeros(5), (640, 480))
    >>> corners.tolist() == sources.tolist(), len(triangles)
    (True, 2)
    """
    width, height = size
    distorted = bool(dist.size) and bool(np.any(dist != 0))
    columns = max(1, math.ceil(width / step_px)) if distorted else 1
    rows = max(1, math.ceil(height / step_px)) if distorted else 1
    grid_u, grid_v = np.meshgrid(np.linspace(-0.5, width - 0.5, columns + 1), np.linspace(-0.5, height - 0.5, rows + 1))
    corners = np.stack([grid_u.ravel(), grid_v.ravel()], axis=1)
    sources = corners.copy()
    if distorted:
        rays = np.stack([(corners[:, 0] - K[0, 2]) / K[0, 0], (corners[:, 1] - K[1, 2]) / K[1, 1],
                         np.ones(len(corners))], axis=1)
        projected, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
        sources = projected.reshape(-1, 2)
    first = (np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)[None, :]).ravel()
    below = first + columns + 1
    triangles = np.concatenate([np.stack([first, below, first + 1], axis=1),
                                np.stack([first + 1, below, below + 1], axis=1)])
    return corners, sources, triangles


def _mesh_node(corners: np.ndarray, sources: np.ndarray, triangles: np.ndarray, size: tuple[int, int],
               texture_size: tuple[int, int]) -> GeomNode:
    """The card: vertices in image pixels about the image's centre (x right, z up), texture coordinates on the
    texture's image part (Panda3D's rows run bottom-up and OpenCV's top-down, so the image's first row is v = 0)."""
    (width, height), (tex_w, tex_h) = size, texture_size
    data = GeomVertexData("ar-webcam-mesh", GeomVertexFormat.getV3t2(), Geom.UHStatic)
    data.uncleanSetNumRows(len(corners))
    rows = np.empty((len(corners), 5), np.float32)
    rows[:, 0] = corners[:, 0] + 0.5 - width / 2
    rows[:, 1] = 0
    rows[:, 2] = height / 2 - (corners[:, 1] + 0.5)
    rows[:, 3] = (sources[:, 0] + 0.5) / tex_w
    rows[:, 4] = (sources[:, 1] + 0.5) / tex_h
    memoryview(data.modifyArray(0)).cast("B")[:] = rows.tobytes()
    primitive = GeomTriangles(Geom.UHStatic)
    primitive.setIndexType(Geom.NT_uint32)
    index = primitive.modifyVertices()
    index.uncleanSetNumRows(triangles.size)
    memoryview(index).cast("B")[:] = triangles.astype(np.uint32).tobytes()
    geom = Geom(data)
    geom.addPrimitive(primitive)
    node = GeomNode("ar-webcam-card")
    node.addGeom(geom)
    return node


def _box_node() -> GeomNode:
    """A unit box (x, y −0.5..0.5, z 0..1) wound outwards, for the diorama's depth pass."""
    data = GeomVertexData("ar-diorama-box", GeomVertexFormat.getV3(), Geom.UHStatic)
    corners = np.array([[x, y, z] for z in (0.0, 1.0) for y in (-0.5, 0.5) for x in (-0.5, 0.5)], np.float32)
    data.uncleanSetNumRows(len(corners))
    memoryview(data.modifyArray(0)).cast("B")[:] = corners.tobytes()
    primitive = GeomTriangles(Geom.UHStatic)
    # Counter-clockwise seen from outside (Panda3D's front faces): bottom, top, front, back, left, right.
    for a, b, c, d in ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (3, 2, 6, 7), (2, 0, 4, 6), (1, 3, 7, 5)):
        primitive.addVertices(a, b, c)
        primitive.addVertices(a, c, d)
    geom = Geom(data)
    geom.addPrimitive(primitive)
    node = GeomNode("ar-diorama-box")
    node.addGeom(geom)
    return node


class _Camera:
    """The validated camera of one frame: K, distortion, image size, and its undistortion mesh (cached)."""

    def __init__(self, K: np.ndarray, dist: np.ndarray, size: tuple[int, int]) -> None:
        self.K, self.dist, self.size = K, dist, size
        self.mesh = undistortion_mesh(K, dist, size)

    def same(self, K: np.ndarray, dist: np.ndarray, size: tuple[int, int]) -> bool:
        return size == self.size and np.array_equal(K, self.K) and np.array_equal(dist, self.dist)


def _parse_frame(value: Any) -> tuple[int, np.ndarray, np.ndarray, np.ndarray] | str:
    """(frame number, image, K, dist) of a well-formed ``aruco.frame``, else a sentence saying what is wrong."""
    if not isinstance(value, dict):
        return f"not a dict but {type(value).__name__}"
    image, number = value.get("image"), value.get("frame")
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return "image is not an (H, W, 3) uint8 array"
    if image.shape[0] < 2 or image.shape[1] < 2:
        return f"image of {image.shape[1]}×{image.shape[0]} px"
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)):
        return "frame is not an integer"
    try:
        K = np.asarray(value.get("K"), dtype=np.float64)
        dist = np.asarray(value.get("dist", []), dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return "K or dist is not numeric"
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        return "K is not a finite 3×3 with positive focal lengths"
    if dist.size not in DIST_LENGTHS or not np.all(np.isfinite(dist)):
        return f"dist has {dist.size} coefficients or a non-finite one"
    return int(number), image, K, dist


def _parse_pose(value: Any) -> np.ndarray | None:
    """The 4×4 table→camera transform (mm) if it is a finite rigid transform, else None."""
    try:
        matrix = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        return None
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or np.linalg.det(rotation) < 0:
        return None
    return matrix


class ARView:
    """The webcam's image behind the 3D scene, the game's camera registered to the table marker.

    ``camera`` is the NodePath the scenes place (ShowBase's ``base.camera``), ``cam`` the NodePath of the Camera
    node under it whose lens is swapped (``base.cam``), ``window`` the graphics output both draw into (``base.win``;
    the background gets a display region of its own, drawn first), ``render`` the 3D root (the world frame),
    ``bus`` the signal bus (``age_s``, ``value``). ``notify(text)`` is told once each time the table marker is lost.

    The miniature: ``miniature_scale`` table metres per world metre (1.0: life-size); ``pivot`` the world point put
    on the marker: ``"avatar"`` (``lead_m`` ahead of the scene's avatar along the scene camera's heading, at the
    height of its feet or ``ground_z_m``; else as ``"camera"``), ``"camera"`` (``focus_distance_m`` ahead of the
    scene's own camera, at ``ground_z_m`` or 0), ``None`` (the world's origin), an (x, y, z) in metres, or a
    callable returning one (or None: as ``"camera"``); read every frame, so the diorama follows a walking avatar.
    ``diorama_size_m`` (table metres, None: no cut) and ``diorama_height_m`` the box the diorama is cut to.
    """

    def __init__(self, bus: Any, *, camera: NodePath, cam: NodePath, window: Any, render: NodePath,
                 notify: Callable[[str], None] | None = None, frame_timeout_s: float = FRAME_TIMEOUT_S,
                 hold_pose_s: float = HOLD_POSE_S, miniature_scale: float = MINIATURE_SCALE,
                 pivot: Any = "avatar", diorama_size_m: float | None = DIORAMA_SIZE_M,
                 diorama_height_m: float = DIORAMA_HEIGHT_M, ground_z_m: float | None = None, lead_m: float = LEAD_M,
                 focus_distance_m: float = FOCUS_DISTANCE_M) -> None:
        if not (isinstance(miniature_scale, (int, float)) and math.isfinite(miniature_scale) and miniature_scale > 0):
            raise ValueError(f"ARView: miniature_scale {miniature_scale!r} must be a number > 0 (table metres per "
                             "world metre, e.g. 0.025 for 1:40, 1.0 for life-size)")
        if not (pivot is None or callable(pivot) or pivot in ("avatar", "camera")
                or (isinstance(pivot, (tuple, list, np.ndarray)) and len(pivot) == 3)):
            raise ValueError(f"ARView: pivot {pivot!r}: use 'avatar', 'camera', None (the world origin), an (x, y, z) "
                             "in metres or a callable returning one")
        if diorama_size_m is not None and not diorama_size_m > 0:
            raise ValueError(f"ARView: diorama_size_m {diorama_size_m!r} must be > 0 (table metres) or None")
        self.bus, self.camera, self.cam, self.window, self.render = bus, camera, cam, window, render
        self.notify = notify
        self.frame_timeout_s, self.hold_pose_s = frame_timeout_s, hold_pose_s
        self.miniature_scale, self.pivot = float(miniature_scale), pivot
        self.diorama_size_m, self.diorama_height_m = diorama_size_m, diorama_height_m
        self.ground_z_m, self.lead_m, self.focus_distance_m = ground_z_m, lead_m, focus_distance_m
        self.pivot_m = np.zeros(3)            # the world point on the marker (last placement)
        self._avatar: NodePath | None = None
        self._avatar_search_frames = 0        # frames until the next search for an avatar (none in the scene)
        self.state = "inactive"
        self.stats = {"frames": 0, "texture_updates": 0, "malformed_frames": 0, "malformed_poses": 0,
                      "size_changes": 0}
        self.last_error = ""                  # what was wrong with the last malformed frame or pose
        self._cam_node: Camera = cam.node()
        self._scene_lens = self._cam_node.getLens()
        self._scene_regions: list[tuple[Any, bool]] = []   # the camera's display regions and whether they drew
        self._saved_transform = None          # the scene's camera transform while AR holds the camera
        self._placed = None                   # the transform AR last gave the camera
        self._frame_number: int | None = None
        self._bad_frame: Any = None           # the last malformed frame (counted once)
        self._shown_frame: Any = None         # the frame dict whose image is on the card
        self._pose_value: Any = None
        self._pose: np.ndarray | None = None  # the last good table→camera transform
        self._camera: _Camera | None = None
        self._image_size: tuple[int, int] | None = None
        self._texture_size: tuple[int, int] = (0, 0)
        self._window_size: tuple[int, int] = (0, 0)
        self._lens: PerspectiveLens | None = None
        self._build_background()
        self._build_mask()

    @classmethod
    def from_base(cls, base: Any, bus: Any, **kwargs: Any) -> ARView:
        """An ARView on a ShowBase's camera, window and render root."""
        return cls(bus, camera=base.camera, cam=base.cam, window=base.win, render=base.render, **kwargs)

    # --- the background ------------------------------------------------------------------------------------------
    def _build_background(self) -> None:
        self.background = NodePath("ar-background")
        self.background.setDepthTest(False)
        self.background.setDepthWrite(False)
        self.background.setLightOff(1)
        self._background_lens = OrthographicLens()
        self._background_lens.setNearFar(-10, 10)
        background_cam = Camera("ar-background-camera", self._background_lens)
        self._background_cam = self.background.attachNewNode(background_cam)
        self.region = self.window.makeDisplayRegion()
        self.region.setSort(BACKGROUND_SORT)
        self.region.setCamera(self._background_cam)
        self.region.setClearColorActive(True)       # the bars of a letterboxed image are black
        self.region.setClearColor((0, 0, 0, 1))
        self.region.setActive(False)
        self.texture = Texture("ar-webcam")
        self.texture.setMinfilter(SamplerState.FT_linear)   # no mipmaps: they would be rebuilt every frame
        self.texture.setMagfilter(SamplerState.FT_linear)
        # Outside the image (the corners an undistortion pulls in) is black, as cv2.undistort leaves it.
        self.texture.setWrapU(SamplerState.WM_border_color)
        self.texture.setWrapV(SamplerState.WM_border_color)
        self.texture.setBorderColor((0, 0, 0, 1))
        self.card: NodePath | None = None

    def _build_mask(self) -> None:
        """The diorama's depth-only pass: the nearest depth over the whole view (a card just beyond the near
        plane), then the depth of the box's far side where the box is; the scene drawn after keeps only what is in
        front of that. Its own graph and camera (the AR lens, the AR camera's pose), so the scene graph is untouched."""
        self.mask = NodePath("ar-diorama-mask")
        self.mask.setAttrib(ColorWriteAttrib.make(ColorWriteAttrib.COff))
        self.mask.setDepthTest(False)
        self.mask.setDepthWrite(True)
        self.mask.setLightOff(1)
        self._mask_cam = self.mask.attachNewNode(Camera("ar-diorama-camera"))
        maker = CardMaker("ar-diorama-cover")
        maker.setFrame(-1, 1, -1, 1)
        self._cover = self._mask_cam.attachNewNode(maker.generate())
        self._cover.setBin("fixed", 0)
        self._cover.setTwoSided(True)
        self._box = self.mask.attachNewNode(_box_node())
        self._box.setAttrib(CullFaceAttrib.makeReverse())     # its far side only: the faces turned away
        self._box.setBin("fixed", 1)
        self.mask_region = self.window.makeDisplayRegion()
        self.mask_region.setSort(MASK_SORT)
        self.mask_region.setCamera(self._mask_cam)
        self.mask_region.setActive(False)

    def _texture_shape(self, width: int, height: int) -> tuple[int, int]:
        """The texture's size: the image's, or the next powers of two where the renderer needs them (the software
        renderer does; the image then fills the texture's top-left corner and the card's UVs crop it)."""
        gsg = self.window.getGsg()
        if gsg is None or gsg.getSupportsTexNonPow2():
            return width, height
        return 1 << (width - 1).bit_length(), 1 << (height - 1).bit_length()

    def _resize(self, width: int, height: int) -> None:
        """A new image size: a texture of that size, black (what the undistortion pulls in from outside the image)."""
        tex_w, tex_h = self._texture_shape(width, height)
        self.texture.setup2dTexture(tex_w, tex_h, Texture.T_unsigned_byte, Texture.F_rgb8)
        self.texture.setRamImage(bytes(tex_w * tex_h * 3))
        self._texture_size = (tex_w, tex_h)
        self._image_size = (width, height)

    def _build_card(self) -> None:
        """The card for this camera and texture: the undistortion mesh, textured with the webcam's image."""
        assert self._camera is not None
        if self.card is not None:
            self.card.removeNode()
        self.card = self.background.attachNewNode(_mesh_node(*self._camera.mesh, self._camera.size,
                                                             self._texture_size))
        self.card.setY(1)
        self.card.setTexture(self.texture)
        self.card.setTwoSided(True)
        self._window_size = (0, 0)           # lay out again

    def _layout(self, window_size: tuple[int, int]) -> None:
        """The card letterboxed in the window; the lens for this window and K."""
        assert self._image_size is not None and self._camera is not None and self.card is not None
        win_w, win_h = window_size
        scale, _, _ = letterbox(self._image_size, window_size)
        self._background_lens.setFilmSize(win_w, win_h)
        self.card.setScale(scale, 1, scale)
        # Lens units are world metres: the table's near and far planes (1 cm and 100 m from the webcam) divided by
        # the scale; the far one never nearer than the scene's own, so AR shows at least as much of the world.
        scale = self.miniature_scale
        self._lens = pinhole_lens(self._camera.K, self._image_size, window_size, near_m=NEAR_M / scale,
                                  far_m=max(FAR_M / scale, self._scene_lens.getFar()))
        self._mask_cam.node().setLens(self._lens)
        # The cover card just beyond the near plane, over the whole film (offset included), with a margin.
        near = self._lens.getNear() * 1.01
        film_w, film_h = self._lens.getFilmSize()
        offset, focal = self._lens.getFilmOffset(), self._lens.getFocalLength()
        self._cover.setPos(0, near, 0)
        self._cover.setScale(near * 1.2 * (film_w / 2 + abs(offset[0])) / focal, 1,
                             near * 1.2 * (film_h / 2 + abs(offset[1])) / focal)
        self._window_size = window_size
        if self.state != "inactive":        # a new K or window while AR holds the camera
            self._cam_node.setLens(self._lens)

    def _upload(self, image: np.ndarray) -> None:
        """The image copied straight into the texture's RAM image (one copy; the card's mesh undistorts it)."""
        tex_w, tex_h = self._texture_size
        height, width = image.shape[:2]
        target = np.frombuffer(memoryview(self.texture.modifyRamImage()), dtype=np.uint8).reshape(tex_h, tex_w, 3)
        np.copyto(target[:height, :width], image)
        self.stats["texture_updates"] += 1

    # --- per frame ----------------------------------------------------------------------------------------------
    def update(self) -> str:
        """Read the bus, refresh the image if there is a new one, place the camera; returns the state."""
        if self.bus.age_s(FRAME_SIGNAL) > self.frame_timeout_s or not self._take_frame():
            self._set_state("inactive")
            return self.state
        self._take_pose()
        # The table is lost when the webcam's own frames go on without it, not when the frames come slowly: a
        # webcam (or its detector) at a few frames per second still tracks, as long as each frame saw the marker.
        tracking = self._pose is not None and self._pose_lag_s() <= self.hold_pose_s
        window_size = (self.window.getXSize(), self.window.getYSize())
        if window_size != self._window_size and min(window_size) > 0:
            self._layout(window_size)
        if self._lens is None:              # a window of no size yet
            self._set_state("inactive")
            return self.state
        self._set_state("tracking" if tracking else "marker_lost")
        if tracking:
            assert self._pose is not None
            self._place_camera(self._pose)
        return self.state

    def _pose_lag_s(self) -> float:
        """How much older the latest table pose is than the latest frame (inf: no pose)."""
        frame, pose = self.bus.get(FRAME_SIGNAL), self.bus.get(POSE_SIGNAL)
        if frame is None or pose is None:
            return math.inf
        return max(0.0, frame.time_s - pose.time_s)

    def _take_frame(self) -> bool:
        """True if there is a good frame to show (the new one, or the last good one when the new one is bad)."""
        value = self.bus.value(FRAME_SIGNAL)
        if value is self._bad_frame:            # counted once, not once per game frame
            return self._lens is not None
        if value is self._shown_frame and value.get("frame") == self._frame_number:
            return True                         # the game draws faster than the webcam: nothing new
        parsed = _parse_frame(value)
        if isinstance(parsed, str):
            self._bad_frame = value
            self._malformed("malformed_frames", f"{FRAME_SIGNAL}: {parsed}")
            return self._lens is not None
        number, image, K, dist = parsed
        if number == self._frame_number:
            return True
        size = (image.shape[1], image.shape[0])
        if size != self._image_size:
            if self._image_size is not None:
                self.stats["size_changes"] += 1
            self._resize(*size)
            self._camera = None
        if self._camera is None or not self._camera.same(K, dist, size):
            self._camera = _Camera(K, dist, size)
            self._build_card()
        self._upload(image)
        self._frame_number, self._shown_frame = number, value
        self.stats["frames"] += 1
        return True

    def _take_pose(self) -> None:
        value = self.bus.value(POSE_SIGNAL)
        if value is None or value is self._pose_value:
            return
        self._pose_value = value
        pose = _parse_pose(value)
        if pose is None:
            self._malformed("malformed_poses", f"{POSE_SIGNAL}: not a finite 4×4 rigid transform")
            return
        self._pose = pose

    def _malformed(self, counter: str, text: str) -> None:
        self.stats[counter] += 1
        if text != self.last_error:
            log.warning("ignored %s", text)
        self.last_error = text

    def _place_camera(self, camera_from_table_mm: np.ndarray) -> None:
        if self._placed is not None and self.camera.getTransform() != self._placed:
            # The scene placed its camera since (a new scene's setup, a follow camera): that is what to give back.
            self._saved_transform = self.camera.getTransform()
        self.pivot_m = self._pivot_point()
        world_from_cam = to_panda_matrix(diorama_camera_pose(camera_from_table_mm, self.miniature_scale, self.pivot_m))
        # The lens sits on ``cam``; ``camera`` is what is placed: undo cam's own offset under it (usually none).
        cam_in_camera = self.cam.getMat(self.camera)
        cam_in_camera.invertInPlace()
        self.camera.setMat(self.render, cam_in_camera * world_from_cam)
        self._placed = self.camera.getTransform()
        if self.diorama_size_m is not None:
            self._mask_cam.setMat(world_from_cam)
            side_m = self.diorama_size_m / self.miniature_scale
            below_m, height_m = DIORAMA_BELOW_M / self.miniature_scale, self.diorama_height_m / self.miniature_scale
            x, y, z = self.pivot_m
            self._box.setPos(x, y, z - below_m)
            self._box.setScale(side_m, side_m, below_m + height_m)

    # --- the pivot ----------------------------------------------------------------------------------------------
    def _pivot_point(self) -> np.ndarray:
        """The world point (m) the diorama stands on the marker with, by ``pivot``."""
        pivot = self.pivot
        if pivot is None:
            return np.zeros(3)
        if isinstance(pivot, str):
            point = self._ahead_of_avatar() if pivot == "avatar" else None
        elif callable(pivot):
            point = pivot()
        else:
            point = pivot
        if point is not None:
            point = np.asarray(point, dtype=np.float64).reshape(-1)
            if point.shape == (3,) and np.all(np.isfinite(point)):
                return point
        return self._camera_focus()

    def _avatar_root(self) -> NodePath | None:
        """The scene's avatar's root (game.avatar's node, its feet), found by name once per scene."""
        avatar = self._avatar
        if avatar is not None and not avatar.isEmpty() and avatar.getTop() == self.render:
            return avatar
        self._avatar = None
        if self._avatar_search_frames > 0:        # a scene without one: look again now and then, not every frame
            self._avatar_search_frames -= 1
            return None
        found = self.render.find(f"**/{AVATAR_NODE}")
        if found.isEmpty():
            self._avatar_search_frames = 30
            return None
        self._avatar = found
        return found

    def _scene_view(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the scene put its camera (world m) and its horizontal heading (unit), though AR holds it now."""
        if self._saved_transform is None:
            matrix = self.camera.getMat(self.render)
        else:
            matrix = LMatrix4f(self._saved_transform.getMat())
            parent = self.camera.getParent()
            if not parent.isEmpty():
                matrix = matrix * parent.getMat(self.render)
        position, forward = matrix.getRow3(3), matrix.getRow3(1)
        heading = np.array([forward[0], forward[1]])
        length = float(np.linalg.norm(heading))
        heading = heading / length if length > 1e-6 else np.array([0.0, 1.0])    # looking straight down
        return np.array([position[0], position[1], position[2]]), heading

    def _ahead_of_avatar(self) -> np.ndarray | None:
        avatar = self._avatar_root()
        if avatar is None:
            return None
        feet = avatar.getPos(self.render)
        _, heading = self._scene_view()
        x, y = np.array([feet[0], feet[1]]) + heading * self.lead_m
        return np.array([x, y, feet[2] if self.ground_z_m is None else self.ground_z_m])

    def _camera_focus(self) -> np.ndarray:
        """The ground ``focus_distance_m`` ahead of the scene's camera, along its heading."""
        position, heading = self._scene_view()
        x, y = position[:2] + heading * self.focus_distance_m
        return np.array([x, y, 0.0 if self.ground_z_m is None else self.ground_z_m])

    def _set_state(self, state: str) -> None:
        if state == self.state:
            return
        previous, self.state = self.state, state
        if previous == "inactive":          # AR takes the camera: the scene's lens, transform and regions kept aside
            self._saved_transform = self.camera.getTransform()
            self._scene_regions = [(region, region.isActive()) for region in self._cam_node.getDisplayRegions()]
            self.region.setActive(True)
            self._cam_node.setLens(self._lens)
        self.mask_region.setActive(state == "tracking" and self.diorama_size_m is not None)
        if state == "inactive":
            self._give_back_camera()
        else:
            # The 3D overlay hidden by its display regions: ShowBase's camera keeps drawing when set inactive.
            for region, was_active in self._scene_regions:
                region.setActive(was_active and state == "tracking")
        if state == "marker_lost" and self.notify is not None:
            self.notify(MARKER_LOST_NOTICE)

    def _give_back_camera(self) -> None:
        self.region.setActive(False)
        self.mask_region.setActive(False)
        self._cam_node.setLens(self._scene_lens)
        for region, was_active in self._scene_regions:
            region.setActive(was_active)
        self._scene_regions = []
        if self._placed is not None and self.camera.getTransform() != self._placed:
            self._saved_transform = self.camera.getTransform()     # the scene moved it last: keep that
        if self._saved_transform is not None:
            self.camera.setTransform(self._saved_transform)
        self._saved_transform = self._placed = None

    @property
    def active(self) -> bool:
        """True while the webcam image is drawn (tracking or not)."""
        return self.state != "inactive"

    @property
    def notice(self) -> str | None:
        """The sentence for the player while the table marker is not seen, else None."""
        return MARKER_LOST_NOTICE if self.state == "marker_lost" else None

    def close(self) -> None:
        """The camera's lens, transform and activity as the scene had them; the background region and card gone."""
        if self.state != "inactive":
            self._give_back_camera()
        self.state = "inactive"
        if not self.background.isEmpty():
            self.window.removeDisplayRegion(self.region)
            self.window.removeDisplayRegion(self.mask_region)
        self.background.removeNode()
        self.mask.removeNode()
        self.card = None
        self._avatar = None


__all__ = ["ARView", "camera_pose_in_table", "diorama_camera_pose", "letterbox", "pinhole_lens", "to_panda_matrix",
           "undistortion_mesh", "MARKER_LOST_NOTICE", "MINIATURE_SCALE"]
