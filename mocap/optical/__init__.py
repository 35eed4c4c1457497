"""The optical front end: IR camera images to unlabelled 3D points (chapter 3.1 of the reference, iotracker).

- `mocap.optical.cameras`: `Camera` (OpenCV conventions, mm) and the camera file (`load_cameras`, `save_cameras`).
- `mocap.optical.frames`: a folder of recorded frames, ``DIR/<camera name>/<frame:06d>.png`` (`FrameFolder`).
- `mocap.optical.simulate`: the simulated IR camera rig: a ring of cameras, blobs rendered with a luminance
  profile, lens distortion, sensor noise, static reflections and body occlusion; wand and L-frame; a whole
  simulated session on disk (`write_simulation`).
- `mocap.optical.blobs`: 2D: threshold, connected components, luminance-weighted centroids, merged-blob splitting.
- `mocap.optical.reconstruct`: 3D: epipolar correspondence, triangulation, reprojection gate, ghost rejection.
- `mocap.optical.wand`: wand calibration by bundle adjustment; the floor from an L-frame.
- `mocap.optical.check`: a camera bumped since calibration, named.
- `mocap.optical.precision`: the Cramér-Rao bound of a rig's 3D points, and the best placement of its cameras.
- `mocap.optical.kernels`: the compiled (numba) per-frame loops of the 2D and 3D; the numpy forms stay as reference.
- `mocap.optical.targets`, `mocap.optical.desp`: rigid targets by distance tables and maximum clique, Horn, DESP.
- ``python -m mocap.optical``: ``reconstruct``, ``calibrate`` and ``simulate`` from the command line.

Everything is in millimetres, world z up, as in the rest of `mocap`; nothing here imports Panda3D or the input layer.
"""
