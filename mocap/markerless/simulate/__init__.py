"""The simulated markerless world: people in the lab, simulated depth sensors (Kinect-like) and RGB cameras.

`world` (the patient the game drives, scripted walkers, ``truth_joints``), `depth_sensor` (`SimulatedDepthSensor`:
what a Kinect v2 running a skeleton tracker reports), `rgb_camera` (calibrated cameras giving 2D keypoints) and
`scenarios` (the 5.4.4.2 walk-through past three sensors, room to room; tuning and report seeds).
"""
