"""The host builds the rig's haptic output from its ``outputs:`` (beside ``graph:``), or none."""
from pathlib import Path

import pytest

from game.app import AppOptions
from host.build import build_haptics
from input_plugins.rig import RIGS_DIR, RigError

GRAPH = "schema: 1\ngraph:\n  type: bus\n  inputs:\n    - type: keyboard\n"


@pytest.mark.parametrize("rig", ["simulated.yaml", "simulated-direct.yaml", "simulated-emg.yaml"])
def test_the_simulated_rigs_wear_the_simulated_sleeve(rig):
    output = build_haptics(AppOptions(rig=RIGS_DIR / rig))
    assert [(d.name, d.tactor_count) for d in output.devices] == [("sleeve", 12)]
    output.close()


def test_a_rig_without_outputs_or_a_connected_game_has_none(tmp_path):
    rig = tmp_path / "plain.yaml"
    rig.write_text(GRAPH)
    assert build_haptics(AppOptions(rig=rig)) is None
    assert build_haptics(AppOptions(connect="127.0.0.1:9999")) is None


@pytest.mark.parametrize("outputs, says", [
    ("outputs: {type: simulated_haptics}\n", "must be a list"),
    ("outputs:\n  - type: warp_buzzer\n", "warp_buzzer"),
])
def test_a_bad_output_is_refused_naming_the_rig_file(tmp_path, outputs, says):
    rig = tmp_path / "bad.yaml"
    rig.write_text(GRAPH + outputs)
    with pytest.raises(RigError) as caught:
        build_haptics(AppOptions(rig=Path(rig)))
    assert "bad.yaml" in str(caught.value) and says in str(caught.value)
