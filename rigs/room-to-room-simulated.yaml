# Two rooms, two nodes (5.4.2, Fig. 5.2 b): the patient's room A, with two simulated depth sensors whose views
# overlap at the treadmill (the origin; the patient faces +x), and room B next door (+y), with one sensor. Each
# room's node is its own process and merges its cells; the root merges the two rooms. Room A's cells are each their
# own process; room B's cell runs inside its node's process (`process: false`), as a node with a local sensor.
# A therapist walks from room B into room A, past the patient, and back, again and again: the tree follows them
# from room to room, and they never take the avatar (the patient is the one on the treadmill).
#   python -m input_plugins run rigs/room-to-room-simulated.yaml --seconds 20 --autopilot
#   python main.py --rig rigs/room-to-room-simulated.yaml
schema: 1
description: Simulated patient and a therapist in two rooms, one node per room (processes), merged at the root
graph:
  type: bus
  inputs:
    - type: markerless_root
      rate_hz: 30
      fuser: filtered
      processes: true
      world: patient
      treadmill_m: [0.0, 0.0, 1.0, 0.5]
      bystander_path_m: [[1.2, 7.0], [1.2, -1.5]]
      tree:
        - node: room_a
          process: true
          children:
            - cell: room_a_left
              type: simulated_depth_sensor
              process: true
              position_m: [3.0, 1.25, 1.3]
              yaw_deg: 180
              seed: 11
            - cell: room_a_right
              type: simulated_depth_sensor
              process: true
              position_m: [3.0, -1.25, 1.3]
              yaw_deg: 180
              seed: 12
        - node: room_b
          process: true
          children:
            - cell: room_b
              type: simulated_depth_sensor
              process: false
              position_m: [3.0, 5.5, 1.3]
              yaw_deg: 180
              seed: 13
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
