# One webcam and MediaPipe Pose (the legacy solutions.pose of mediapipe 0.10.14, its "full" model): the patient's
# joints from the image, placed in the lab by the camera's pose, turned into the game's body signals. The webcam
# cell runs in its own process (capture and detection, 30-60 ms a frame, never hold up the game).
# Put the camera 2-3 m in front of the patient (who faces +x, the camera looking back at them: yaw 180), about
# 1.2 m high, the whole body in view; measure its position (or calibrate it with a ChArUco board:
# input_plugins.devices.markerless.charuco_extrinsics) and give it below. `device:` is an OpenCV index ("0"), a
# /dev/video path or a video file. One camera cannot see walking speed well, nor head rotation from behind: the
# Configure scene's table (markerless.measures) says what this rig measures right now.
#   python -m input_plugins run rigs/webcam.yaml --seconds 10
#   python main.py --rig rigs/webcam.yaml
schema: 1
description: One webcam with MediaPipe Pose (a process), the markerless body signals
graph:
  type: bus
  inputs:
    - type: markerless_root
      rate_hz: 30
      fuser: filtered
      world: none
      treadmill_m: [0.0, 0.0, 1.0, 0.6]
      tree:
        - cell: webcam
          type: webcam
          process: true
          device: "0"
          position_m: [2.2, 0.0, 1.2]
          yaw_deg: 180
          pitch_deg: -8
          camera: ""            # a camera file (K, dist) from `python -m input_plugins.aruco calibrate`
          anchor: pnp           # pnp (the person's apparent size) or floor (feet on the floor)
