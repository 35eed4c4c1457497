# The thesis's wide-area setup (5.4.4.2) on the simulated patient, no hardware: three simulated depth sensors
# (Kinect v2: 70.6° x 60°, 0.5-4.5 m, NiTE-like confidence, noise growing with distance, self-occlusion, users lost
# at the frustum's edge) side by side, 2.5 m apart at 1.3 m, level, all looking back along -x at the patient, who
# faces +x on the treadmill at the origin. The treadmill stands where the views of kinect_b and kinect_c overlap
# (each sees the patient from 1.25 m to one side, 3 m away); kinect_a extends the area to -y.
# Each cell is its own process (pyzmq over loopback, explicit endpoints); the root merges them (the filtered
# fuser), picks the patient (the one on the treadmill) and turns the joints into every body signal the game reads.
#   python -m input_plugins run rigs/wide-area-simulated.yaml --seconds 10 --autopilot
#   python main.py --rig rigs/wide-area-simulated.yaml
# A therapist walking through the views (never taking the avatar):
#   bystander_path_m: [[1.5, 3.5], [1.5, -6.0]]
# On one core: `processes: false` (the same cells, merged in this process).
schema: 1
description: Simulated patient seen by three simulated depth sensors (a process each), merged at one root
graph:
  type: bus
  inputs:
    - type: markerless_root
      rate_hz: 30
      fuser: filtered
      processes: true
      world: patient
      patient_position_m: [0.0, 0.0]
      treadmill_m: [0.0, 0.0, 1.0, 0.5]      # centre x, y, half length, half width (m): its person is the patient
      bystander_path_m: []
      tree:
        - cell: kinect_a
          type: simulated_depth_sensor
          process: true
          position_m: [3.0, -3.75, 1.3]
          yaw_deg: 180
          pitch_deg: 0
          seed: 1
        - cell: kinect_b
          type: simulated_depth_sensor
          process: true
          position_m: [3.0, -1.25, 1.3]
          yaw_deg: 180
          pitch_deg: 0
          seed: 2
        - cell: kinect_c
          type: simulated_depth_sensor
          process: true
          position_m: [3.0, 1.25, 1.3]
          yaw_deg: 180
          pitch_deg: 0
          seed: 3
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
