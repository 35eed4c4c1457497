# The simulated patient with a simulated EMG amplifier: raw trapezius EMG at 2048 Hz goes through the
# real EMG chain (high-pass, 50 Hz notch, RMS over 128 samples) before the game sees it; a simulated ECG
# goes through the real R-peak detector to become heart.rate_bpm.
schema: 1
description: Simulated patient, EMG through the real filter chain
graph:
  type: bus
  inputs:
    - type: simulated_patient
      id: body
      publish_emg: false
      inputs:
        - type: keyboard
    - type: emg_filter
      notch_hz: 50
      inputs:
        - type: emg_simulator
          inputs:
            - ref: body
    - type: heart_rate
      rate_hz: 512
      inputs:
        - type: ecg_simulator
          inputs:
            - ref: body
# The haptic output: the simulated twelve-tactor sleeve, drawn on screen as its tactors light up.
outputs:
  - type: simulated_haptics
    name: sleeve
    tactors: 12
