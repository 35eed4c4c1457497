# The whole optical chain on the simulated patient, no hardware: the patient on the treadmill (keyboard, or the
# scripted patient in --autoplay) is watched by four simulated IR cameras around a 3 x 3 x 2 m volume, each camera
# its own process rendering its images and finding their blobs; the blobs come back over loopback ZeroMQ, are
# matched frame by frame and reconstructed into 3D points, and the skeleton tracker turns those into every body
# signal the game reads, exactly as from a marker source.
# At open: a simulated wand is waved and the cameras calibrated from it (the L-frame sets the floor), unless
# `cameras:` names a camera file; the subject's skeleton is calibrated as in rigs/simulated.yaml.
#   python -m input_plugins run rigs/optical-simulated.yaml --seconds 20 --autopilot
#   python main.py --rig rigs/optical-simulated.yaml
# On a slow machine: `images: false` (noisy projections instead of rendered images) or a smaller `width`/`height`.
schema: 1
description: Simulated patient seen by four simulated IR cameras (a process each), reconstruction and tracking
graph:
  type: bus
  inputs:
    - type: mocap_tracker
      inputs:
        - type: optical_reconstruction
          inputs:
            - type: optical_cameras
              source: simulated
              count: 4
              width: 1280
              height: 1024
              rate_hz: 60
              processes: true
              images: true
              cameras: ""           # a camera file here skips the wand calibration at open
              inputs:
                - type: simulated_patient
                  rate_hz: 60
                  publish_body: false
                  inputs:
                    - type: keyboard
outputs:
  - type: simulated_haptics
    name: sleeve
    tactors: 12
