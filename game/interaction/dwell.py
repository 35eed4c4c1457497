"""Hover-and-dwell selection: hold the pointer on a button for ``dwell_s`` and it is pressed, no mouse needed.

Rules (docs/interaction.md):

- a selection needs the same key hovered continuously for ``dwell_s``, measured from the first frame it was seen;
- a gap (nothing hovered) shorter than ``grace_s`` is forgiven: the clock pauses instead of restarting, so a
  tremor across a button's edge does not throw the patient's progress away; hovering *another* key restarts at once;
- after a selection the same key has to be left (for longer than ``grace_s``) and re-entered before it can be
  selected again, so holding still on "Play again" never plays twice;
- a hand merely passing over a target (for less than ``dwell_s``) never selects.

    >>> dwell = DwellSelector(dwell_s=0.5, grace_s=0.2)
    >>> [dwell.update("play", 0.1) for _ in range(7)]
    [None, None, None, None, None, 'play', None]
    >>> dwell.progress, dwell.hovering
    (0.0, 'play')

``progress`` (0..1) is what the ring shows; it drops to 0 after a selection until the key is entered again.
"""
from __future__ import annotations

import math

#: float sums of frame times (ten 0.1 s frames make 0.9999999999999999 s) still count as the full time
_EPS_S = 1e-9


class DwellSelector:
    """Turn the technique's per-frame ``hovered`` key into selections."""

    def __init__(self, dwell_s: float = 1.0, grace_s: float = 0.2) -> None:
        if not (math.isfinite(dwell_s) and dwell_s > 0):
            raise ValueError(f"DwellSelector dwell_s must be a positive number of seconds, got {dwell_s!r}")
        if not (math.isfinite(grace_s) and 0 <= grace_s < dwell_s):
            raise ValueError(f"DwellSelector grace_s must be at least 0 and shorter than dwell_s ({dwell_s}), "
                             f"got {grace_s!r}")
        self.dwell_s, self.grace_s = float(dwell_s), float(grace_s)
        self.reset()

    def reset(self) -> None:
        """Forget the current hover (a new menu appeared)."""
        self.hovering: str | None = None
        self.held_s = 0.0            # continuous hover so far (gaps within grace are not counted)
        self.gap_s = 0.0             # how long the hovered key has been missing
        self.armed = False           # False after a selection, until the key is left and re-entered
        self.selections = 0

    @property
    def progress(self) -> float:
        """0..1 of the dwell reached by the current hover; 0 when nothing can be selected."""
        if self.hovering is None or not self.armed:
            return 0.0
        return min(1.0, self.held_s / self.dwell_s)

    def update(self, hovered: str | None, dt_s: float) -> str | None:
        """Advance by one frame of ``dt_s`` seconds; the key selected on this frame, else None."""
        dt = float(dt_s) if isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0 else 0.0
        if hovered is not None and hovered == self.hovering:
            self.gap_s = 0.0
            self.held_s += dt
            if self.armed and self.held_s + _EPS_S >= self.dwell_s:
                self.armed = False
                self.selections += 1
                return hovered
            return None
        if hovered is None:
            if self.hovering is not None:
                self.gap_s += dt
                if self.gap_s + _EPS_S >= self.grace_s:       # left for good: the key may be selected again on re-entry
                    self.hovering, self.held_s, self.gap_s, self.armed = None, 0.0, 0.0, False
            return None
        self.hovering, self.held_s, self.gap_s, self.armed = hovered, 0.0, 0.0, True   # a new key: start its clock
        return None
