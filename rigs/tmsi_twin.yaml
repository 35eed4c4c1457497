# The real TMSi driver against the amplifier's twin, for a developer without a Mobi: the twin answers the start-up
# on a pseudo-terminal (FrontendInfo, IDData, VLDeltaInfo) and streams VLDelta blocks at 256 a second (2048 Hz,
# 8 samples per block), which go through the real decoding, sawtooth check and EMG chain:
#   python -m input_plugins run rigs/tmsi_twin.yaml --seconds 5
schema: 1
description: TMSi driver against its twin on a pseudo-terminal, EMG through the real filter chain
graph:
  type: bus
  inputs:
    - type: emg_filter
      rate_hz: 2048
      notch_hz: 50
      channels: [emg.trapezius_left.rms_uv, emg.trapezius_right.rms_uv]
      inputs:
        - type: tmsi
          twin: true
          channels: [0, 1]
