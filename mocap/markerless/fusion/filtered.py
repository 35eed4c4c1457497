"""The better merge: per-joint Kalman filters fed by every cell, weighted by confidence, bones held to length.

`ThesisFuser` forgets everything between frames and uses only the most confident cells, so each joint jumps by
the difference between two sensors whenever the set of best cells changes (at every hand-over), and all of one
sensor's noise goes straight through. `FilteredFuser` instead keeps, per global person and joint, a
constant-velocity Kalman filter (position and velocity, the same 2 × 2 covariance for the three axes) and, every
frame:

1. predicts each joint to the frame's time (process noise per joint: a hand accelerates more than the pelvis);
2. takes every cell's position (carried forward to the frame's time with the person's walking velocity when the
   cell's latest message is older: cells are not synchronised) of the joint as a measurement with the standard deviation
   ``sigma_m × cell_scale / confidence ** confidence_power`` (an "inferred" joint at 0.5 counts 1/16 of a tracked
   one: it still helps when nothing better sees the joint, and barely moves it otherwise), where ``cell_scale``
   is that cell's running noise level relative to the others (its residuals against the fused estimate, with
   ``adapt_cells``; off by default: on the walk-through its residuals mostly measure the filter's own lag), and
   the confidence is relative to the joint's most confident view;
3. weighs down a measurement whose innovation is beyond ``gate_sigma`` standard deviations (a Huber-like
   weight ``gate² / d²`` rather than a hard cut, so a joint whose cells all agree on a new place still gets
   there, smoothly: no re-initialisation jump);
4. combines the cells by inverse variance and updates the filter once, its correction per joint and frame at most
   ``max_correction_m_s`` × the frame time (a step in the measurements, a view joining or an inferred joint turning
   tracked, is spread over frames; motion comes through the prediction);
5. holds the bones (and the hip and shoulder widths) to the person's own lengths (with what is left of 4's per-frame
   budget, at least a fifth: a length just learnt is reached over frames): each length is the running median of its
   lengths while both ends are seen confidently, pooled with its left/right counterpart (the side every sensor
   walking past sees well gives the far side's length); the fused joints are moved along their bones towards those
   lengths (the less certain end moves more: variance over confidence²), which takes out the error along the bone
   that no single view can;
6. (before 2) takes, in a view that infers the pelvis but sees the hips better, the middle of its hips as well
   (the canonical pelvis: MediaPipe's is exactly that, Kinect's SpineBase a centimetre or two above), plus the
   person's own offset from it learnt while all three are tracked, blended by the confidences;
7. (before 2 as well) takes, in a view that sees one shoulder (hip) and the neck (pelvis) better than the other
   shoulder (hip), the mirror image of the near one about the upright line through the centre, blended by the
   confidences (``mirror_sides``): walking past a sensor, the far shoulder and hip are only inferred, pulled
   towards it, while the near ones are tracked; the result keeps the inferred confidence (so a measure of trunk
   tilt still knows the far side was not seen);
   and moves the view's hidden (inferred) arm or leg below such a far shoulder (hip) with it (``anchor_limbs``):
   the tracker put the whole hidden limb too near the sensor, onto the occluding body's surface, so its shape
   relative to its root is far better than its place (on the walk-through an inferred far elbow, wrist or hand
   errs ~13 cm towards the sensor, ~2 cm relative to the far shoulder). Given the sensors' positions
   (``sensor_positions_m`` {cell: (x, y, z)} or `set_sensor_position`: a rig knows them from the cells'
   extrinsics), only the root's correction in depth is carried, along each joint's own line of sight; without them
   its part along the body's horizontal left-right axis (roughly that line of sight: a little less accurate);
8. coasts a joint nobody sees on its prediction (velocity damped, confidence decaying) for ``max_coast_s``,
   then gives it up (NaN, confidence 0).

Hand-over is smooth because the filter's state carries over when the set of cells changes. A person's global id
comes from the `Associator`. No smoothing over future frames: every output is the filter's estimate at the
frame's time (no added latency).

On the simulated walk-through (5.4.4.2, `bench.markerless`'s scoring: the best single sensor's joint-frames),
report seeds 100-119: 37.7 % below the best sensor without the sensors' positions, 38.3 % with them (tuning seeds
0-7: 36.2 %, 36.6 %); 30.7 % (31.3 %) below the thesis's merge; hand-over jumps beyond the true motion at most
8.8 cm (8.7 cm).

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX
>>> from mocap.markerless.pose import PersonPose, PoseMessage
>>> def cell(name, t, x, conf=1.0):
...     p = PersonPose.empty(1)
...     p.positions_m[INDEX["pelvis"]], p.confidence[INDEX["pelvis"]] = (x, 0.0, 1.0), conf
...     return PoseMessage(name, t, 0, [p])
>>> fuser = FilteredFuser(rate_hz=30.0)
>>> for k in range(60):                         # walking at 1 m/s along x, one tracked cell and one inferred one
...     t = k / 30
...     [person] = fuser.update(t, [cell("a", t, t), cell("b", t, t + 0.2, conf=0.5)])
>>> round(float(person.positions_m[INDEX["pelvis"], 0]) - 59 / 30, 3), person.person_id   # the inferred one: +1 mm
(0.001, 1)
>>> fuser.update(2.0, [])
[]
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mocap.markerless.fusion.association import Associator
from mocap.markerless.fusion.thesis import _merge_rotations
from mocap.markerless.fusion.views import N_JOINTS, View
from mocap.markerless.joints import BONES, INDEX, JOINTS
from mocap.markerless.pose import PersonPose, PoseMessage

# Process noise (white acceleration, m²/s³) per joint: the torso and head move slowly and smoothly, the arms'
# and legs' ends swing with accelerations of several g during gait and reaching.
_ENDS = ("wrist", "hand", "ankle", "heel", "foot")
_MIDDLE = ("elbow", "knee")
PROCESS_NOISE = np.array([12.0 if n.split("_")[0] in _ENDS else 4.5 if n.split("_")[0] in _MIDDLE else 1.2
                          for n in JOINTS])

# The links held to length: the stick figure's bones, and the body's widths at the hips and shoulders (rigid enough
# to hold, and what keeps a far-side hip or shoulder that every side-on sensor only infers at the body's width).
LINKS: tuple[tuple[str, str], ...] = BONES + (("hip_l", "hip_r"), ("shoulder_l", "shoulder_r"))
_PARENT = np.array([INDEX[p] for p, _ in LINKS])
_CHILD = np.array([INDEX[c] for _, c in LINKS])
N_BONES = len(BONES)
_PELVIS, _HIP_L, _HIP_R = INDEX["pelvis"], INDEX["hip_l"], INDEX["hip_r"]
N_LINKS = len(LINKS)


def _mirror(name: str) -> str:
    return name[:-2] + {"_l": "_r", "_r": "_l"}[name[-2:]] if name.endswith(("_l", "_r")) else name


# A link's left/right counterpart (itself for the spine and the widths): a person's limbs are the same length on
# both sides, so the side a sensor sees well gives the length the far, inferred side is held to.
_MIRROR = np.array([LINKS.index((_mirror(p), _mirror(c))) if (_mirror(p), _mirror(c)) in LINKS else k
                    for k, (p, c) in enumerate(LINKS)])
_TO_PARENT = np.zeros((N_JOINTS, N_LINKS))          # incidence: a link's correction to its ends, as matrix products
_TO_PARENT[_PARENT, np.arange(N_LINKS)] = 1.0
_TO_CHILD = np.zeros((N_JOINTS, N_LINKS))
_TO_CHILD[_CHILD, np.arange(N_LINKS)] = 1.0
_INCIDENCE = _TO_PARENT + _TO_CHILD
BONE_BUFFER = 240           # samples per bone for the running median (8 s at 30 Hz)
BONE_REFRESH = 10           # frames between median refreshes once the estimate has settled
STRONG = 0.8                # a confidence at least this says "tracked" (NiTE's 1, MediaPipe's visible)
CELL_SCALE_RATE = 0.05      # weight of the newest frame in a cell's running noise level
CELL_SCALE_RANGE = (0.5, 5.0)
MIRROR_POWER = 4.0          # the mirror image against the far side by confidence⁴ (0.94 : 0.06 for 1 : 0.5)
MAX_AGE_S = 0.2             # a message older than this is carried forward no further (a stalled cell's guess)


class FilteredFuser:
    """``people = fuser.update(time_s, messages)``: one filtered `PersonPose` per global person seen now."""

    def __init__(self, rate_hz: float = 30.0, sigma_m: float = 0.04, confidence_power: float = 2.0,
                 gate_sigma: float = 3.0, max_coast_s: float = 0.5, bone_stiffness: float = 0.8,
                 bone_min_samples: int = 15, process_noise: np.ndarray | None = None,
                 adapt_cells: bool = False, absolute_power: float = 2.0, max_correction_m_s: float = 1.5,
                 derive_pelvis: bool = True, mirror_sides: bool = True, anchor_limbs: bool = True,
                 sensor_positions_m: Mapping[str, Sequence[float]] | None = None,
                 associator: Associator | None = None) -> None:
        self.mirror_sides = mirror_sides
        self.anchor_limbs = anchor_limbs
        self.sensor_positions_m: dict[str, np.ndarray] = {}
        for cell, position in (sensor_positions_m or {}).items():
            self.set_sensor_position(cell, position)
        self.derive_pelvis = derive_pelvis
        self.absolute_power = absolute_power
        self.max_correction_m_s = max_correction_m_s
        self.rate_hz = rate_hz
        self.sigma_m = sigma_m
        self.confidence_power = confidence_power
        self.gate_sigma = gate_sigma
        self.max_coast_s = max_coast_s
        self.bone_stiffness = bone_stiffness
        self.bone_min_samples = bone_min_samples
        self.process_noise = PROCESS_NOISE.copy() if process_noise is None else np.asarray(process_noise, float)
        self.adapt_cells = adapt_cells
        self.associator = associator or Associator()
        self.reset()

    def reset(self) -> None:
        self.associator.reset()
        self._people: dict[int, _PersonFilter] = {}
        self.cell_scale: dict[str, float] = {}
        self._last_update_s: float | None = None

    def set_sensor_position(self, cell: str, position_m: Sequence[float] | None) -> None:
        """Where a cell's sensor is (lab axes, m; None: unknown): the line of sight along which an occluded joint's
        depth is unreliable (`_anchor_hidden_limbs`). A rig knows it from the cell's extrinsics."""
        if position_m is None:
            self.sensor_positions_m.pop(cell, None)
            return
        value = np.asarray(position_m, dtype=float)
        if value.shape != (3,) or not np.isfinite(value).all():
            raise ValueError(f"sensor position of cell {cell!r}: expected [x, y, z] in metres, got {position_m!r}")
        self.sensor_positions_m[cell] = value

    def _sensor_array(self, views: Sequence[View]) -> np.ndarray | None:
        """(V, 3) each view's sensor position, NaN rows where unknown; None when none is known."""
        if not self.sensor_positions_m:
            return None
        nan = np.full(3, np.nan)
        return np.stack([self.sensor_positions_m.get(v.cell, nan) for v in views])

    def bone_lengths_m(self, person_id: int) -> dict[str, float]:
        """The person's bone lengths as the fuser holds them ("parent-child": metres); empty while unknown."""
        state = self._people.get(person_id)
        if state is None:
            return {}
        return {f"{p}-{c}": float(v) for (p, c), v in zip(LINKS, state.bone_m, strict=True) if np.isfinite(v)}

    def update(self, time_s: float, messages: Sequence[PoseMessage]) -> list[PersonPose]:
        out: list[PersonPose] = []
        previous_s, self._last_update_s = self._last_update_s, time_s
        for gid, views in self.associator.update(time_s, messages):
            state = self._people.get(gid)
            if state is None:
                state = self._people[gid] = _PersonFilter()
            # back after every cell lost them (absent from the last update: nothing was shown in between)
            back = state.time_s is not None and previous_s is not None and state.time_s < previous_s - 1e-9
            out.append(self._step(gid, state, time_s, views, back))
        for gid in [g for g in self._people if g not in self.associator.tracks]:
            del self._people[gid]
        return out

    # --- one person's frame -----------------------------------------------------------------------------------------

    def _step(self, gid: int, s: _PersonFilter, time_s: float, views: Sequence[View], back: bool = False
              ) -> PersonPose:
        # Whole-array operations only (masks through np.where, no boolean-index writes): at 3 cells x 27 joints
        # numpy's per-call overhead, not arithmetic, is the cost.
        dt = 0.0 if s.time_s is None else max(0.0, time_s - s.time_s)
        s.time_s = time_s if s.time_s is None else max(s.time_s, time_s)
        live = ~np.isnan(s.x[:, 0])
        if dt > 0:
            q = self.process_noise
            s.x += s.v * dt
            s.p00 += dt * (2 * s.p01 + dt * s.p11) + q * (dt ** 3 / 3)
            s.p01 += dt * s.p11 + q * (dt ** 2 / 2)
            s.p11 += q * dt

        z = np.stack([v.positions_m for v in views])                        # (V, J, 3), NaN where not seen
        c = np.stack([v.confidence for v in views])                        # (V, J), 0 where not seen
        if self.derive_pelvis:
            z, c = _pelvis_from_hips(z, c, s.pelvis_offset_m)
        if self.mirror_sides:
            mirrored, c = _mirror_far_side(z, c)
            if self.anchor_limbs:
                mirrored = _anchor_hidden_limbs(z, mirrored, c, self._sensor_array(views))
            z = mirrored
        # A cell's latest message may be a frame or two old (cells are not synchronised): carry it forward to now
        # with the person's floor velocity (the association's, smooth: a joint's own filtered velocity is too
        # noisy to extrapolate with).
        age = np.clip(time_s - np.array([v.time_s for v in views]), 0.0, MAX_AGE_S)
        track = self.associator.tracks.get(gid)
        if age.any() and track is not None:
            drift = np.array([track.velocity_xy_m_s[0], track.velocity_xy_m_s[1], 0.0])
            z = z + age[:, None, None] * drift
        seen = c > 0
        # Confidence relative to the best view of the joint: an inferred joint counts little beside a tracked one,
        # but alone it is followed nearly as closely as a tracked one would be (a lone low weight only adds lag).
        relative = c / np.maximum(c.max(axis=0), 1e-6)
        base = self.sigma_m ** 2
        if self.adapt_cells:
            scale = np.array([self.cell_scale.get(v.cell, 1.0) for v in views])
            base = base * (scale / np.median(scale))[:, None] ** 2          # relative: sigma_m sets the level
        r_inv = relative ** (2 * self.confidence_power) * c ** (2 * self.absolute_power) / base   # 1/variance
        if any(v.weight != 1.0 for v in views):          # a node's merge of n sensors: n measurements' worth
            r_inv = r_inv * np.array([v.weight for v in views])[:, None]
        z0 = np.where(seen[..., None], z, 0.0)
        x0 = np.where(live[:, None], s.x, 0.0)
        e = z0 - x0
        # squared innovation per degree of freedom over its variance (p00 + r), written with 1/r (no infinities)
        d2 = np.einsum("vjk,vjk->vj", e, e) * r_inv / (3 * (s.p00 * r_inv + 1.0))
        weight = np.where(live, np.minimum(1.0, self.gate_sigma ** 2 / np.maximum(d2, 1e-12)), 1.0)
        info_v = weight * r_inv
        info = info_v.sum(axis=0)
        measured = info > 0
        safe = np.where(measured, info, 1.0)
        zbar = np.einsum("vj,vjk->jk", info_v, z0) / safe[:, None]
        rbar = 1.0 / safe

        # First sight: start there, at rest. Back after all cells lost the person: the coasted state is stale (a
        # foot predicted on for a quarter second is 30 cm off), and nothing was shown meanwhile, so restart each
        # seen joint where the cells see it now, at rest (no catching up over frames, no overshoot).
        start = measured & (~live | back)
        upd = measured & live
        gain = s.p00 + rbar
        k0 = np.where(upd, s.p00 / gain, 0.0)
        k1 = np.where(upd, s.p01 / gain, 0.0)
        innovation = np.where(upd[:, None], zbar - x0, 0.0)
        # A step in the measurements (a view joining with its own small calibration error, an inferred joint
        # turning tracked) is spread over frames: the correction per frame is capped; motion itself is not (it
        # comes through the prediction).
        correction = k0[:, None] * innovation
        size = np.sqrt(np.einsum("jk,jk->j", correction, correction))
        shrink = np.minimum(1.0, self.max_correction_m_s * max(dt, 1.0 / self.rate_hz) / np.maximum(size, 1e-12))
        s.x = np.where(start[:, None], zbar, s.x + correction * shrink[:, None])
        s.v = np.where(start[:, None], 0.0, s.v + (k1 * shrink)[:, None] * innovation)
        p01 = s.p01
        s.p11 = np.where(start, 1.0, s.p11 - k1 * p01)
        s.p01 = np.where(start, 0.0, (1 - k0) * p01)
        s.p00 = np.where(start, rbar, (1 - k0) * s.p00)
        best = (c * weight).max(axis=0)
        s.conf = np.where(measured, np.maximum(best, 0.05), s.conf)
        s.last_seen_s = np.where(measured, time_s, s.last_seen_s)

        coasting = live & ~measured
        if dt > 0 and coasting.any():
            s.v = np.where(coasting[:, None], s.v * np.exp(-dt / 0.2), s.v)   # no data: the joint comes to rest
            s.conf = np.where(coasting, s.conf * np.exp(-dt / 0.25), s.conf)
            lost = coasting & (time_s - s.last_seen_s > self.max_coast_s)
            if lost.any():
                s.x = np.where(lost[:, None], np.nan, s.x)
                s.v = np.where(lost[:, None], 0.0, s.v)
                s.conf = np.where(lost, 0.0, s.conf)

        strong = measured & (c.max(axis=0) >= STRONG)
        s.learn_bones(strong, self.bone_min_samples)
        if self.bone_stiffness > 0:
            # one budget per joint and frame for all corrections (the filter's, then the bones' with what is left,
            # at least a fifth): what the output moves beyond its prediction, whatever moved it
            budget = self.max_correction_m_s * max(dt, 1.0 / self.rate_hz)
            s.hold_bones(self.bone_stiffness, np.maximum(budget - size * shrink, 0.2 * budget))
        if self.derive_pelvis:
            s.learn_pelvis_offset(strong)
        if self.adapt_cells:
            self._adapt(views, c, z0, s)

        positions = s.x.copy()
        confidence = np.where(np.isfinite(positions[:, 0]), s.conf, 0.0)
        person = PersonPose(gid, positions, confidence)
        if any(v.orientations_xyzw is not None for v in views):
            person.orientations_xyzw = _merge_rotations(views, np.where(seen, weight * c, 0.0))
        return person

    def _adapt(self, views: Sequence[View], c: np.ndarray, z0: np.ndarray, s: _PersonFilter) -> None:
        """Each cell's noise level from its tracked joints' residuals against the fused estimate (robust: median)."""
        if len(views) < 2:
            return                        # one view: its residual is only the filter's lag, not its noise
        strong = c >= STRONG
        residual = np.linalg.norm(z0 - np.nan_to_num(s.x)[None], axis=2)      # (V, J)
        for k, view in enumerate(views):
            use = strong[k] & np.isfinite(s.x[:, 0])
            if use.sum() < 5:
                continue
            level = float(np.median(residual[k, use])) / (self.sigma_m * 1.0)     # ~1 for a nominal cell
            old = self.cell_scale.get(view.cell, 1.0)
            new = (1 - CELL_SCALE_RATE) * old + CELL_SCALE_RATE * level
            self.cell_scale[view.cell] = float(np.clip(new, *CELL_SCALE_RANGE))


def _pelvis_from_hips(z: np.ndarray, c: np.ndarray, offset_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each view's pelvis blended with the middle of its hips (plus the person's offset) where it sees the hips
    better than the pelvis (by their mean confidence): the pelvis lies inside the body, so a sensor from the side
    infers it, pulled towards itself, while it still tracks the near hip."""
    c_left, c_right, c_own = c[:, _HIP_L], c[:, _HIP_R], c[:, _PELVIS]
    c_mid = np.where((c_left > 0) & (c_right > 0), (c_left + c_right) / 2, 0.0)
    better = c_mid > c_own
    if not better.any():
        return z, c
    middle = (z[:, _HIP_L] + z[:, _HIP_R]) / 2 + offset_m
    share = np.where(better, c_mid ** 2 / np.maximum(c_mid ** 2 + c_own ** 2, 1e-12), 0.0)
    own = np.where((c_own > 0)[:, None], z[:, _PELVIS], middle)
    z = z.copy()
    c = c.copy()
    z[:, _PELVIS] = np.where(better[:, None], share[:, None] * middle + (1 - share[:, None]) * own, z[:, _PELVIS])
    c[:, _PELVIS] = np.where(better, np.maximum(c_own, np.minimum(c_left, c_right)), c_own)
    return z, c


# (far joint, its mirror, the centre it is mirrored about): a torso is left/right symmetric about its upright axis
_MIRRORED = np.array([[INDEX[a], INDEX[b], INDEX[m]] for a, b, m in (
    ("shoulder_r", "shoulder_l", "neck"), ("shoulder_l", "shoulder_r", "neck"),
    ("hip_r", "hip_l", "pelvis"), ("hip_l", "hip_r", "pelvis"))])


def _mirror_far_side(z: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """In a view that sees one shoulder (hip) better than the other, blend the other with the mirror image of the
    first about the upright line through the neck (pelvis), by the confidences: a sensor from the side infers the
    far shoulder and hip pulled towards itself, but tracks the near ones and the centre."""
    far, near, centre = _MIRRORED[:, 0], _MIRRORED[:, 1], _MIRRORED[:, 2]
    c_far, c_src = c[:, far], np.minimum(c[:, near], c[:, centre])          # (V, 4)
    better = c_src > c_far
    if not better.any():
        return z, c
    mirrored = z[:, near].copy()                                            # (V, 4, 3)
    mirrored[..., :2] = 2 * z[:, centre, :2] - z[:, near, :2]               # horizontal reflection, height kept
    src, own_w = c_src ** MIRROR_POWER, c_far ** MIRROR_POWER
    share = np.where(better, src / np.maximum(src + own_w, 1e-12), 0.0)
    own = np.where((c_far > 0)[..., None], z[:, far], mirrored)
    blended = share[..., None] * mirrored + (1 - share[..., None]) * own
    z = z.copy()
    c = c.copy()
    z[:, far] = np.where(better[..., None], blended, z[:, far])
    c[:, far] = np.where(better, np.maximum(c_far, 0.5 * c_src), c_far)
    return z, c


# The limbs' bones from the shoulders and hips outwards, by depth from the root (parents before children: a shift
# flows down the chain, one whole level at a time).
def _limb_levels() -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    roots = {"shoulder_l", "shoulder_r", "hip_l", "hip_r"}
    levels: list[tuple[np.ndarray, np.ndarray]] = []
    done = set(roots)
    while True:
        level = [(p, c) for p, c in BONES if p in done and c not in done]
        if not level:
            return tuple(levels)
        levels.append((np.array([INDEX[p] for p, _ in level]), np.array([INDEX[c] for _, c in level])))
        done |= {c for _, c in level}


_LIMB_LEVELS = _limb_levels()


def _anchor_hidden_limbs(raw: np.ndarray, moved: np.ndarray, c: np.ndarray, sensors_m: np.ndarray | None = None
                         ) -> np.ndarray:
    """Move each view's hidden (inferred) arm or leg with its root where `_mirror_far_side` moved the root: the
    tracker placed the whole hidden limb from the same occluded depth (onto the occluder's surface, too near the
    sensor), so the limb's shape relative to its root is better than its place (relative to the far shoulder, an
    inferred elbow, wrist or hand errs along the line of sight by ~2 cm, against ~13 cm on its own). A joint the
    view tracks keeps its place and stops the shift. Where the view's sensor position is known (``sensors_m``,
    (V, 3), NaN rows unknown) only the root's correction in depth is carried, along each joint's own line of
    sight: across it the root's correction also holds the root's own random error, which the limb's joints do not
    share; without it, the correction's part along the body's horizontal left-right axis (the sensor's line of
    sight, roughly, when it sees one side and not the other)."""
    shift = np.where(np.isfinite(moved), moved - raw, 0.0)                     # (V, J, 3): the roots' corrections
    if not shift.any():
        return moved
    hidden = (c > 0) & (c < STRONG)
    out = moved.copy()
    if sensors_m is not None and np.isfinite(sensors_m).all():
        ray = np.where(np.isfinite(raw), raw, moved) - sensors_m[:, None, :]
        ray = ray / np.maximum(np.sqrt(np.einsum("vjk,vjk->vj", ray, ray)), 1e-9)[..., None]
        depth = np.einsum("vjk,vjk->vj", shift, ray)                         # (V, J): m further from the sensor
        for parent, child in _LIMB_LEVELS:
            depth[:, child] = np.where(hidden[:, child], depth[:, parent], 0.0)
            out[:, child] = raw[:, child] + depth[:, child, None] * ray[:, child]
        return out
    if sensors_m is not None:             # some views' sensors known, some not: the known ones by depth
        known = np.isfinite(sensors_m).all(axis=1)
        by_depth = _anchor_hidden_limbs(raw[known], moved[known], c[known], sensors_m[known])
        rest = _anchor_hidden_limbs(raw[~known], moved[~known], c[~known], None)
        out[known], out[~known] = by_depth, rest
        return out
    # Without the sensor's position: the part of each root's correction along the body's left-right axis (near root
    # to far root, horizontal), which is roughly the line of sight of a sensor that sees one side and not the other.
    far, near = _MIRRORED[:, 0], _MIRRORED[:, 1]
    axis = moved[:, far] - moved[:, near]                                      # (V, 4, 3)
    axis[..., 2] = 0.0
    axis = axis / np.maximum(np.sqrt(np.einsum("vrk,vrk->vr", axis, axis)), 1e-9)[..., None]
    along = np.einsum("vrk,vrk->vr", shift[:, far], axis)[..., None] * axis
    shift[:, far] = np.where(np.isfinite(along), along, shift[:, far])
    for parent, child in _LIMB_LEVELS:
        carried = np.where(hidden[:, child, None], shift[:, parent], 0.0)
        shift[:, child] = carried
        out[:, child] = raw[:, child] + carried
    return out


class _PersonFilter:
    """The filter state of one global person."""

    def __init__(self) -> None:
        self.time_s: float | None = None
        self.x = np.full((N_JOINTS, 3), np.nan)
        self.v = np.zeros((N_JOINTS, 3))
        self.p00 = np.ones(N_JOINTS)
        self.p01 = np.zeros(N_JOINTS)
        self.p11 = np.ones(N_JOINTS)
        self.conf = np.zeros(N_JOINTS)
        self.last_seen_s = np.full(N_JOINTS, -np.inf)
        self.samples = np.full((BONE_BUFFER, N_LINKS), np.nan)
        self.count = np.zeros(N_LINKS, dtype=int)
        self.bone_m = np.full(N_LINKS, np.nan)
        self.pelvis_offset_m = np.zeros(3)
        self._frames = 0

    def learn_bones(self, strong: np.ndarray, min_samples: int) -> None:
        both = strong[_PARENT] & strong[_CHILD]
        if both.any():
            d = self.x[_CHILD] - self.x[_PARENT]
            length = np.sqrt(np.einsum("bk,bk->b", d, d))
            cols = np.nonzero(both)[0]
            self.samples[self.count[cols] % BONE_BUFFER, cols] = length[cols]
            self.count[cols] += 1
        self._frames += 1
        settling = bool(((self.count < 4 * min_samples) & (self.count >= min_samples)).any())
        if self._frames % (3 if settling else BONE_REFRESH) == 0:
            n = np.minimum(self.count, BONE_BUFFER)
            ready = n >= min_samples
            if ready.any():
                ordered = np.sort(self.samples, axis=0)                  # NaN (empty slots) sort last
                cols = np.arange(N_LINKS)
                lo, hi = ordered[(n - 1) // 2 % BONE_BUFFER, cols], ordered[n // 2 % BONE_BUFFER, cols]
                median = np.where(ready, (lo + hi) / 2, np.nan)
                mirrored = median[_MIRROR]
                both = np.isfinite(median) & np.isfinite(mirrored)
                # the two sides' mean, or the one side known (weighted by samples, as the better-seen side is surer)
                w, wm = n.astype(float), n[_MIRROR].astype(float)
                self.bone_m = np.where(both, (median * w + mirrored * wm) / np.maximum(w + wm, 1.0),
                                       np.where(np.isfinite(median), median,
                                                np.where(np.isfinite(mirrored), mirrored, self.bone_m)))

    def learn_pelvis_offset(self, strong: np.ndarray) -> None:
        """The person's pelvis relative to the middle of the hips, while all three are tracked."""
        if strong[_PELVIS] and strong[_HIP_L] and strong[_HIP_R]:
            middle = (self.x[_HIP_L] + self.x[_HIP_R]) / 2
            self.pelvis_offset_m = 0.95 * self.pelvis_offset_m + 0.05 * (self.x[_PELVIS] - middle)

    def hold_bones(self, stiffness: float, max_step_m: float | np.ndarray = np.inf) -> None:
        """Move both ends of every bone of known length along it towards that length (Jacobi steps), each joint by
        at most ``max_step_m`` this frame (a length just learnt, or a joint far off it, is reached over frames,
        not in one jump)."""
        known = np.isfinite(self.bone_m)
        if not known.any():
            return
        before = self.x
        target = np.where(known, self.bone_m, 0.0)
        # the end less certain moves more: the filter's variance over the confidence (an inferred joint, 0.5,
        # moves four times as far as a tracked one with the same variance)
        uncertain = self.p00 / np.maximum(self.conf, 0.05) ** 2
        pp, pc = uncertain[_PARENT], uncertain[_CHILD]
        share_parent = pp / (pp + pc)
        for _ in range(2):
            d = self.x[_CHILD] - self.x[_PARENT]
            length = np.sqrt(np.einsum("bk,bk->b", d, d))
            ok = known & (length > 1e-6)                                  # NaN lengths compare False
            excess = np.where(ok, (length - target) / np.where(ok, length, 1.0), 0.0)
            step = np.where(ok[:, None], d, 0.0) * (stiffness * excess)[:, None]     # (B, 3): shorten by this
            # (ndarray.dot: for these small shapes several times faster than the matmul operator)
            correction = (_TO_PARENT.dot(step * share_parent[:, None])
                          - _TO_CHILD.dot(step * (1 - share_parent)[:, None]))
            degree = _INCIDENCE.dot(ok.astype(float))
            self.x = self.x + correction / np.maximum(degree, 1.0)[:, None]
        if np.isfinite(max_step_m).any():
            moved = self.x - before
            size = np.sqrt(np.einsum("jk,jk->j", moved, moved))
            self.x = before + moved * np.minimum(1.0, max_step_m / np.maximum(size, 1e-12))[:, None]
