"""Refusals: a stage that finds the trial cannot give a usable skeleton raises `Refused` with what to record
instead; `calibrate` reports it, and nothing is written.

    raise Refused("the trial is 1.0 s long; record at least 2 s of gym motion")
    raise no_motion(data.labels)          # every joint lacked motion: says so, naming the markers
"""
from __future__ import annotations


class Refused(Exception):
    """Why the trial was refused (``problem``); ``still`` when no joint moved at all; ``warnings`` the refusing
    stage had found before it refused (the stages before it report their own)."""

    def __init__(self, problem: str, still: bool = False, warnings: list[str] | None = None) -> None:
        super().__init__(problem)
        self.problem = problem
        self.still = still
        self.warnings = list(warnings or [])


def no_motion(labels: list[str]) -> Refused:
    """The refusal of a trial in which no joint moved, naming the file's markers (``labels``) when it has any.

    >>> no_motion(["LFHD", "*12"]).problem.split(";")[0]
    "all markers moved as one rigid body: no joint moved in this trial, so no joint can be found (the file's \
labels: LFHD)"
    """
    named_labels = [label for label in labels if label and not label.startswith("*")]
    named = (f" (the file's labels: {', '.join(named_labels[:12])}{' …' if len(named_labels) > 12 else ''})"
             if named_labels else "")
    return Refused("all markers moved as one rigid body: no joint moved in this trial, so no joint can be found"
                   f"{named}; record a gym motion instead: start in the T-pose, then move every joint (neck, "
                   "shoulders, elbows, wrists, spine, hips, knees, ankles) through its range for 10-20 s",
                   still=True)
