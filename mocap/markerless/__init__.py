"""Markerless tracking: poses from webcams and depth sensors, merged across sensors into one skeleton.

`joints` is the canonical joint set and its mappings (MediaPipe, COCO, Kinect v2); `pose` the message a cell or
node sends; `fusion` merges cells; `body` turns a fused person into the game's movement signals; `simulate` the
simulated depth sensors and people; `python -m mocap.markerless detect|fuse|align` the command line.
"""
