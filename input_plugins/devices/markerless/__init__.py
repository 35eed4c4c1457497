"""Markerless tracking in the input graph: cells (one sensor each), nodes merging them, a tree in processes (5.4).

- `cells`: the cell kinds behind one protocol (``simulated_depth_sensor``, ``kinect_recording``, ``kinect_live``,
  ``webcam``);
- `process`: a cell or a node in its own process (``python -m input_plugins.devices.markerless.process SPEC``),
  pyzmq over explicit ``tcp://127.0.0.1`` endpoints, gone when its parent is; `wire`: what travels;
- `tree`: a node: triggers its children, merges their poses (`mocap.markerless.fusion`), drops the quiet ones,
  restarts the dead ones with backoff;
- `root`: ``markerless_root``, the tree's root as one input-graph node: the patient picked, the body signals out
  (`mocap.markerless.body`);
- `measure`: the tree over loopback processes, counted (messages lost) and timed (cell to signal latency):
  ``python -m input_plugins.devices.markerless.measure --cells 8``;
- `webcam` and `charuco_extrinsics`: the webcam cell's worker and a camera's pose from a ChArUco board.

The library work (joints, pose messages, fusion, the simulated world and sensors) is `mocap.markerless`; this
package only runs it live. ``rigs/wide-area-simulated.yaml`` is the thesis's three-sensor setup (5.4.4.2)::

    simulated_patient -> markerless_root (3 simulated depth-sensor cells, a process each) -> bus
"""
