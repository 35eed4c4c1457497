"""Razer Hydra (Sixense): ``codec`` (52-byte reports, the mode feature report), ``driver`` (``hydra``), ``twin``."""
