# The default simulated rig (rigs/simulated.yaml: the simulated patient seen by a simulated optical tracker) plus a
# simulated webcam on the desk watching ArUco markers: a table marker (id 0, 80 mm) lying fixed, and a pointer marker
# (id 1, 50 mm) on a stick circling over it. The webcam's images are rendered and go through the real detection, so
# aruco.<id>.pose, aruco.table.pose, aruco.camera_from_table, aruco.pointer.pose and aruco.frame (the image for the
# AR view) come out exactly as from a real webcam (docs/aruco.md).
#   python main.py --rig rigs/aruco-simulated.yaml
#   python -m input_plugins run rigs/aruco-simulated.yaml --seconds 10
# A real webcam: replace `simulated: true` by `capture: "0"` and `camera: webcam.yaml` (python -m input_plugins.aruco
# calibrate ... --out webcam.yaml), and give the printed markers' sizes.
schema: 1
description: Simulated patient seen by a simulated optical tracker, and a simulated webcam watching ArUco markers
graph:
  type: bus
  inputs:
    - type: mocap_tracker
      inputs:
        - type: simulated_markers
          inputs:
            - type: simulated_patient
              rate_hz: 60
              publish_body: false
              inputs:
                - type: keyboard
    - type: aruco_markers
      simulated: true
      rate_hz: 20                 # rendering and detecting each frame costs a core's fraction; a webcam runs at its own
      marker_mm: 50
      marker_sizes_mm: {0: 80}
      table_id: 0
      pointer_id: 1
      pointer_tip_mm: [0, -120, 0]
outputs:
  - type: simulated_haptics
    name: sleeve
    tactors: 12
