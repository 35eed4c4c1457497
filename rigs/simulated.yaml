# The default rig: no hardware. A simulated patient on a treadmill, moved with the keyboard
# (see the README's key table); in --autoplay the scripted patient moves it instead.
schema: 1
description: Simulated patient driven by the keyboard
graph:
  type: bus
  inputs:
    - type: simulated_patient
      rate_hz: 60
      inputs:
        - type: keyboard
