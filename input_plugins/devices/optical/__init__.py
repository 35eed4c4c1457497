"""Optical cameras in the input graph: IR camera images to 2D blobs (a process per camera) to 3D points.

- ``optical_cameras`` (`input_plugins.devices.optical.cameras`): the cameras, ``source: simulated | folder | uvc``
  (`simulated`, `folder`, `uvc`), each optionally in its own process (`process`), sending their blobs over
  loopback ZeroMQ in the format of `messages`;
- ``optical_reconstruction`` (`reconstruction`): frames matched by index or time, reconstructed into
  ``mocap.points`` (mm), which ``mocap_tracker`` reads as from any marker source;
- ``rigid_targets`` (`targets`): 6-DOF targets (head band, pointer, treadmill frame) found in ``mocap.points``.

The library work (cameras, 2D, 3D, wand calibration, targets) is `mocap.optical`; this package only runs it live.
``rigs/optical-simulated.yaml`` is the whole chain on the simulated patient::

    simulated_patient -> optical_cameras (4 processes) -> optical_reconstruction -> mocap_tracker -> bus
"""
