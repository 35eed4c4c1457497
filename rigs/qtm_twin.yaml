# The real Qualisys QTM marker source against QTM's twin on 127.0.0.1: the twin greets, answers the protocol
# version and streams 3DNoLabels data packets of a simulated walk (subject 41 at 3 km/h, 36 markers, lab noise,
# occlusions and ghosts) at 60 Hz. The game reads mocap.points; put a mocap_tracker with the subject's skeleton
# on top to get the movement signals:
#   python -m input_plugins run rigs/qtm_twin.yaml --seconds 5
schema: 1
description: Qualisys QTM marker source against its twin on loopback (a simulated walk)
graph:
  type: bus
  inputs:
    - type: marker_source
      source: qualisys
      twin: true
