"""The haptic devices (sinks) and their twins.

| type | module | twin |
|---|---|---|
| ``simulated_haptics`` | `haptics.devices.simulated` | it is one |
| ``vibrotactor_board`` | `haptics.devices.vibrotactor_board` | `haptics.devices.board_twin`, behind a pty |
| ``bhaptics`` | `haptics.devices.bhaptics` | `haptics.devices.bhaptics_twin`, a websocket Player on 127.0.0.1 |
| ``thirdspace_vest`` | `haptics.devices.thirdspace_vest` | `haptics.devices.thirdspace_twin`, a HID bus of its own |

`haptics.devices.base` holds the interface (`HapticDevice`) and the rig-file entry (`build_device`).
"""
