# No hardware and no tracker: the simulated patient on a treadmill publishes its body signals itself (moved with
# the keyboard, see the README's key table; in --autoplay the scripted patient moves it). Lighter than the default
# rig, which sees the same patient through a simulated optical tracker and the real skeleton tracking.
schema: 1
description: Simulated patient publishing its own signals (no tracker)
graph:
  type: bus
  inputs:
    - type: simulated_patient
      rate_hz: 60
      inputs:
        - type: keyboard
# The haptic output: the simulated twelve-tactor sleeve, drawn on screen as its tactors light up.
outputs:
  - type: simulated_haptics
    name: sleeve
    tactors: 12
