"""Skeleton calibration from unlabelled markers, end to end (reference 3.2.1 and 4.2), as a pipeline of stages.

    from mocap.io import read_points
    result = calibrate(read_points("gym.c3d"))
    if result.ok:
        result.skeleton.save("patient.skeleton.yaml")
    else:
        print(result.problems)          # why it refused, and what to record instead

Each stage is a function in a module named for it, returning its result and a small info record (the two that
only judge, screening and scoring, return the record alone); the `Calibration` (its problems, warnings and
numbers) is built from the info records of the stages that ran, and keeps them in ``stages``. A stage that finds
the trial unusable raises `refusal.Refused`, and the calibration is refused with its reasons, never written.

1. `screening`: long enough, enough markers in view
2. `linking`: frames linked into fragments, cut where one took over a neighbouring marker
3. `noise`: smoothed, the usable fragments kept, the noise floor that says how rigid "rigid" is
4. `marker_merging`: fragments merged into physical markers, markers grouped by rigidity
5. `clustering`: the segments, those seen too seldom dropped
6. `topology`: joint costs as a minimum spanning tree, split segments merged, one body kept
7. `joint_placement`: the joints, and the tree measured again once the first joints are known
8. `mending`: fragments linked to the wrong marker mended by the joints
9. `bone_naming`: bone names from a template
10. `assembly`: rigid segments assembled into the skeleton, with the error of formula 4.2
11. `scoring`: markers, segments and the whole skeleton judged against the limits
"""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from mocap.calibrate.assembly import Assembled, AssemblyInfo, assemble
from mocap.calibrate.bone_naming import NamingInfo, name_bones
from mocap.calibrate.clustering import ClusteringInfo, segments_of
from mocap.calibrate.correspondence import Fragments
from mocap.calibrate.joint_placement import JointPlacementInfo, place_joints
from mocap.calibrate.joint_tree import joint_at_frames
from mocap.calibrate.linking import LinkingInfo, link_frames
from mocap.calibrate.marker_merging import MergingInfo, merge_marker_sets
from mocap.calibrate.mending import MendingInfo, mend_fragments
from mocap.calibrate.noise import NoiseInfo, measure_noise
from mocap.calibrate.outcome import (
    MAX_ERROR_MM2,
    MAX_MARKER_MM,
    MAX_SEGMENT_ERROR_MM2,
    Calibration,
    CalibrationOptions,
)
from mocap.calibrate.refusal import Refused
from mocap.calibrate.scoring import ScoringInfo, score
from mocap.calibrate.screening import MIN_SECONDS, ScreeningInfo, screen_trial
from mocap.calibrate.topology import TopologyInfo, find_topology
from mocap.io import PointData
from mocap.poi import JOINT_POIS

__all__ = ["MAX_ERROR_MM2", "MAX_MARKER_MM", "MAX_SEGMENT_ERROR_MM2", "MIN_SECONDS", "Calibration",
           "CalibrationOptions", "StageReport", "calibrate", "joint_at_frames"]


STAGES = ("screening", "linking", "noise", "merging", "clustering", "topology", "joints", "mending", "naming",
          "assembly", "scoring")


@dataclass
class StageReport:
    """The info records of the stages that ran, in order, and what the calibration gives back from them."""
    screening: ScreeningInfo | None = None
    linking: LinkingInfo | None = None
    noise: NoiseInfo | None = None
    merging: MergingInfo | None = None
    clustering: ClusteringInfo | None = None
    topology: TopologyInfo | None = None
    joints: JointPlacementInfo | None = None
    mending: MendingInfo | None = None
    naming: NamingInfo | None = None
    assembly: AssemblyInfo | None = None
    scoring: ScoringInfo | None = None
    refusal: Refused | None = None
    fragments: Fragments | None = None
    assembled: Assembled | None = None

    def calibration(self, source: str, rate_hz: float) -> Calibration:
        """The outcome: problems and warnings in the order the stages found them, numbers from their records."""
        result = Calibration(source, None, np.inf, rate_hz=rate_hz, fragments=self.fragments)
        for found in (self.screening, self.topology, self.joints, self.naming, self.scoring):
            if found is not None:
                result.warnings += found.warnings
        for judged in (self.naming, self.scoring):
            if judged is not None:
                result.problems += judged.problems
        if self.refusal is not None:
            result.warnings += self.refusal.warnings
            result.problems.append(self.refusal.problem)
        if self.noise is not None:
            result.rigid_mm = self.noise.rigid_mm
        if self.refusal is not None and self.refusal.still:
            result.lacked_motion = list(JOINT_POIS)
        else:       # the naming's joints, then those the scoring found no motion for, each once
            named = self.naming.lacked_motion if self.naming is not None else []
            unmoved = self.scoring.unmoved if self.scoring is not None else []
            result.lacked_motion = list(dict.fromkeys([*named, *unmoved]))
        if self.assembled is not None and self.assembly is not None:
            result.skeleton = self.assembled.skeleton
            result.error_mm2 = self.assembly.error_mm2
            result.joints = self.assembly.joints
            result.marker_names = self.assembled.skeleton.marker_names
            result.fragment_marker = self.assembled.fragment_marker
            result.joint_centres_mm = self.assembled.joint_centres_mm
        result.pool = self.scoring.pool if self.scoring is not None else Counter()
        result.stages = {name: info for name in STAGES if (info := getattr(self, name)) is not None}
        return result


def calibrate(data: PointData, options: CalibrationOptions | None = None) -> Calibration:
    """Calibrate a skeleton from one trial's unlabelled points."""
    options = options or CalibrationOptions()
    started = time.perf_counter()
    say = options.progress or _quiet
    report = StageReport()
    try:
        report.screening = screen_trial(data)
        say("linking frames", 0.05)
        report.fragments, report.linking = link_frames(data, options)
        trial, report.noise = measure_noise(report.fragments, data, options, report.linking.from_labels)
        say("merging marker sets", 0.2)
        markers, report.merging = merge_marker_sets(trial)
        say("clustering segments", 0.35)
        segments, report.clustering = segments_of(trial, markers, data.labels)
        say("finding the topology", 0.45)
        body, report.topology = find_topology(trial, segments, markers, data.labels)
        say("placing the joints", 0.55)
        placed, report.joints = place_joints(trial, body, options)
        mended, report.mending = mend_fragments(trial, body.segments, placed)
        say("naming the bones", 0.8)
        naming, report.naming = name_bones(trial, mended, placed.edges, options)
        say("fitting rigid segments", 0.85)
        report.assembled, report.assembly = assemble(trial, mended, placed.edges, naming, data, options)
        report.scoring = score(trial, report.assembled, naming.names, markers, report.screening.visible_per_frame,
                               options)
    except Refused as refused:
        report.refusal = refused
    result = report.calibration(str(data.path), data.rate_hz)
    result.seconds = time.perf_counter() - started
    if report.refusal is None:
        say("done", 1.0)
    return result


def _quiet(stage: str, fraction: float) -> None:
    """No progress shown."""
