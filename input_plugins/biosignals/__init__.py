"""Biosignals: EMG and ECG processing as pure functions, wrapped as streaming nodes (reference 6.6.4).

>>> import numpy as np
>>> from input_plugins.biosignals.filters import emg_envelope
>>> rms, info = emg_envelope(np.random.default_rng(0).normal(0, 10, 4096), rate_hz=2048)
>>> round(float(rms[-1]), 0) in (8.0, 9.0, 10.0, 11.0)
True
"""
