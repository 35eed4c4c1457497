"""`python -m mocap track`: the labelled C3D, BVH and CSV it writes, and its JSON; bad input gets a message."""
import csv
import json

import numpy as np
import pytest

from mocap.__main__ import main
from mocap.io import read_points, write_c3d
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton

LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    folder = tmp_path_factory.mktemp("track")
    trial = simulate_trial(seed=51, motion="free", seconds=4.0, artefacts=LAB)
    write_c3d(folder / "trial.c3d", [f"M{c}" for c in range(trial.points_mm.shape[1])], trial.points_mm, 60.0)
    truth_skeleton(trial.body, trial.layout).save(folder / "skeleton.yaml")
    return folder, trial


def test_track_writes_labelled_points_bvh_and_csv(tracked, capsys):
    folder, trial = tracked
    code = main(["track", str(folder / "skeleton.yaml"), str(folder / "trial.c3d"), "--out", str(folder / "out.c3d"),
                 "--bvh", str(folder / "out.bvh"), "--csv", str(folder / "out.csv"), "--virtual-set", "helen_hayes"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["frames"] == 240 and summary["labelled_fraction"] > 0.9
    assert set(summary["ms_per_frame"]) == {"median", "p99"} and summary["reinitialisations"] >= 1
    labelled = read_points(folder / "out.c3d")
    assert labelled.frames == 240
    assert set(trial.layout.names) <= set(labelled.labels)
    assert "JOINT:head" in labelled.labels and "JOINT:upper_torso" not in labelled.labels   # the root has none
    assert "POI:wrist_l" in labelled.labels and "LASI" in labelled.labels
    # A labelled marker is where the simulator put it.
    m = labelled.labels.index(trial.layout.names[0])
    seen = np.isfinite(labelled.points_mm[:, m, 0]) & np.isfinite(trial.markers_mm[:, 0, 0])
    assert np.abs(labelled.points_mm[seen, m] - trial.markers_mm[seen, 0]).max() < 0.01
    bvh = (folder / "out.bvh").read_text().splitlines()
    assert bvh[0] == "HIERARCHY" and sum(line.strip().startswith("JOINT") for line in bvh) == 14
    assert "Frames: 240" in bvh and len(bvh[bvh.index("Frames: 240") + 2].split()) == 6 + 3 * 14
    rows = list(csv.reader((folder / "out.csv").read_text().splitlines()))
    assert len(rows) == 241 and "forearm_l.flexion_deg" in rows[0] and "head.rotation_deg" in rows[0]


@pytest.mark.parametrize("which, expected", [("skeleton", "no such skeleton"), ("trial", "none.c3d: no such file")])
def test_missing_inputs_give_a_message_not_a_trace(tracked, capsys, which, expected):
    folder, _ = tracked
    skeleton = folder / ("none.yaml" if which == "skeleton" else "skeleton.yaml")
    trial = folder / ("none.c3d" if which == "trial" else "trial.c3d")
    assert main(["track", str(skeleton), str(trial), "--out", str(folder / "x.c3d")]) == 2
    result = json.loads(capsys.readouterr().out)
    assert not result["ok"] and expected in result["error"]
