"""Merging cells: the people across cells, the thesis's merge and the filtered one, triangulation, the patient.

- `association.Associator`: global person ids across cells (Hungarian on floor position), stable at hand-over;
- `thesis.ThesisFuser`: the reference's merge (5.4.3.2 b), the baseline;
- `filtered.FilteredFuser`: per-joint Kalman filters weighted by confidence, bones held to the person's lengths;
- `triangulation`: confidence-weighted multi-view DLT of 2D keypoints from calibrated cameras, refined;
- `patient.PatientSelector`: which fused person drives the avatar (selected, or the one on the treadmill).

Both fusers: ``people = fuser.update(time_s, messages)`` (the latest `PoseMessage` of each cell) -> one
`PersonPose` per global person seen now; ``fuser.reset()``.

>>> from mocap.markerless.fusion import FilteredFuser, ThesisFuser
>>> FilteredFuser().update(0.0, []), ThesisFuser().update(0.0, [])
([], [])
"""
from mocap.markerless.fusion.association import Associator
from mocap.markerless.fusion.filtered import FilteredFuser
from mocap.markerless.fusion.thesis import ThesisFuser

__all__ = ["Associator", "FilteredFuser", "ThesisFuser"]
