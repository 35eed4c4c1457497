# The simulated patient in its own process, served to the game over loopback TCP:
#   python -m input_plugins run rigs/serve-simulated.yaml
#   python main.py --connect 127.0.0.1:5757
schema: 1
description: Simulated patient on autopilot, served on 127.0.0.1:5757
graph:
  type: tcp_server
  host: 127.0.0.1
  port: 5757
  inputs:
    - type: simulated_patient
      autopilot: true
