# The default rig: no hardware. A simulated patient on a treadmill, moved with the keyboard (see the README's key
# table; in --autoplay the scripted patient moves it), watched by a simulated optical tracker. The tracker's subject
# is calibrated once at start from a simulated gym motion with the real calibration, and every body signal the
# game reads (walking speed, reaches, head angles, the avatar's pose) comes out of the real skeleton tracker.
# rigs/simulated-direct.yaml skips the tracker: the simulated patient publishes its signals itself.
# The haptic output: a simulated twelve-tactor arm sleeve, drawn on screen as the tactors light up (outputs:).
schema: 1
description: Simulated patient seen by a simulated optical tracker, through the real calibration and tracking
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
outputs:
  - type: simulated_haptics
    name: sleeve
    tactors: 12
