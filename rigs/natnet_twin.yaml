# The real OptiTrack NatNet marker source against Motive's twin on 127.0.0.1, unicast: Connect to the twin's
# command port, the version (4.1) from its ServerInfo, then FrameOfData packets of a simulated walk at 60 Hz, kept
# coming by a keep-alive every second. No multicast group is joined:
#   python -m input_plugins run rigs/natnet_twin.yaml --seconds 5
schema: 1
description: OptiTrack NatNet marker source against its twin on loopback (a simulated walk)
graph:
  type: bus
  inputs:
    - type: marker_source
      source: natnet
      twin: true
