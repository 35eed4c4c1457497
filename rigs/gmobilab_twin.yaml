# The real g.MOBIlab driver against the amplifier's twin on a pseudo-terminal (57600 baud 8N1, raw mode): channel
# selection answered with 0x63, then headerless int16 frames at 256 Hz through the real EMG chain:
#   python -m input_plugins run rigs/gmobilab_twin.yaml --seconds 5
schema: 1
description: g.MOBIlab driver against its twin on a pseudo-terminal, EMG through the real filter chain
graph:
  type: bus
  inputs:
    - type: emg_filter
      rate_hz: 256
      highpass_hz: 10
      channels: [emg.trapezius_left.rms_uv, emg.trapezius_right.rms_uv]
      inputs:
        - type: gmobilab
          twin: true
          channels: [5, 6]
