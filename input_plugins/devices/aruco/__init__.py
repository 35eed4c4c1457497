"""ArUco markers in the input graph: ``aruco_markers`` (`source`) reads a webcam, a video, a folder of images or the
simulated table (`capture`) in its own thread and publishes each marker's pose, the table marker's frame and the
pointer's tip. The detection, rendering and calibration are `input_plugins.aruco`; docs/aruco.md is the guide.
"""
