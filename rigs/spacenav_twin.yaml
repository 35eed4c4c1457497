# The real SpaceNavigator drivers against the device's twins, for a developer without the device: a spacenavd on a
# private unix socket sending v0 motion events at 60 Hz, and a SpaceNavigator (046D:C626) on a twin HID bus
# sending reports 1-3. Both play the same 8 s hand on the cap: a push forward, a twist to the left, button 0.
# The HID one is published under hid.* so the two can be compared:
#   python -m input_plugins run rigs/spacenav_twin.yaml --seconds 8
schema: 1
description: SpaceNavigator drivers (spacenavd socket and raw HID) against their twins
graph:
  - type: bus
    inputs:
      - type: spacenav
        twin: true
  - type: bus
    prefix: hid.
    inputs:
      - type: spacenav_hid
        twin: true
