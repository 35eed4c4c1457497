# A desk at home or in the clinic: the simulated body for what has no sensor yet, spoken commands from
# the microphone, and a SpaceNavigator (through spacenavd, or straight over USB) to steer the island.
# Devices that are not plugged in are reported lost and retried; the rest of the rig keeps running.
schema: 1
description: Simulated body, microphone commands, SpaceNavigator
graph:
  type: bus
  inputs:
    - type: simulated_patient
      inputs:
        - type: keyboard
    - type: speech
    - type: spacenav
    - type: spacenav_hid
