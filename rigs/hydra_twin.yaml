# The real Razer Hydra driver against the device's twin on a twin HID bus: silent until the driver sends the
# motion-mode feature report (after 1 s without reports), then 52-byte reports at 60 Hz: the left controller still,
# the right one circling with its stick half forward (pointer.velocity):
#   python -m input_plugins run rigs/hydra_twin.yaml --seconds 5
schema: 1
description: Razer Hydra driver against its twin on a twin HID bus
graph:
  type: bus
  inputs:
    - type: hydra
      twin: true
