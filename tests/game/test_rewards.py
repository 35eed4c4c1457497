"""Reward rules: values, set bonuses, effort, tablets by number and type; rules file errors."""
import copy

import pytest
import yaml

from game.errors import ConfigError
from game.rewards import RULES_PATH, Inventory, RewardRules
from game.story import load_tablets


@pytest.fixture
def rules():
    return RewardRules.load()


@pytest.fixture
def data():
    return yaml.safe_load(RULES_PATH.read_text())


def test_artifact_types_have_different_values(rules):
    values = [a.value for a in rules.artifacts.values()]
    assert len(set(values)) == len(values) >= 3


def test_points_add_up_by_value(rules):
    inventory = Inventory()
    rules.grant(inventory, {"shell": 2, "coin": 1}, source="t")
    assert inventory.points(rules) == 2 * rules.artifacts["shell"].value + rules.artifacts["coin"].value


def test_a_set_of_the_same_type_gives_a_bonus_once(rules):
    inventory = Inventory()
    first = rules.grant(inventory, {"coin": rules.set_size - 1}, source="t")
    assert first.bonus_points == 0
    second = rules.grant(inventory, {"coin": 1}, source="t")
    assert second.bonus_points == rules.set_bonus("coin") > 0
    third = rules.grant(inventory, {"coin": 1}, source="t")
    assert third.bonus_points == 0
    assert inventory.bonus_points == rules.set_bonus("coin")


def test_mixed_types_do_not_make_a_set(rules):
    inventory = Inventory()
    award = rules.grant(inventory, {"shell": 2, "coin": 2, "jade": 1}, source="t")
    assert award.bonus_points == 0


def test_two_sets_in_one_grant_count_twice(rules):
    inventory = Inventory()
    award = rules.grant(inventory, {"shell": 2 * rules.set_size}, source="t")
    assert award.bonus_points == 2 * rules.set_bonus("shell")


def test_tablets_need_points_and_types(rules):
    tablet = next(t for t in rules.tablets if t.types)
    inventory = Inventory(tablets=[t.number for t in rules.tablets if t.number < tablet.number])
    # Plenty of points but in the wrong type: still locked.
    wrong = next(k for k in rules.artifacts if k not in tablet.types)
    inventory.counts = {wrong: 1000}
    assert not rules.tablet_ready(tablet, inventory)
    assert tablet.number not in rules.unlock(inventory)
    inventory.counts.update(tablet.types)
    assert rules.tablet_ready(tablet, inventory)
    assert tablet.number in rules.unlock(inventory)


def test_tablets_unlock_in_order_never_skipping(rules):
    inventory = Inventory(counts={k: 1000 for k in rules.artifacts})
    assert rules.unlock(inventory) == list(range(1, 10))
    inventory = Inventory(counts={"mask": 1000})   # tablet 2 needs shells: nothing after 1 opens
    assert rules.unlock(inventory) == [1]


def test_nine_tablets_each_with_story(rules):
    tablets = load_tablets()
    assert [t.number for t in tablets] == list(range(1, 10)) == [t.number for t in rules.tablets]
    assert all(len(t.text.split()) > 30 and t.title for t in tablets)


def test_effort_is_rewarded_when_performance_lags(rules):
    inventory = Inventory()
    award = rules.grant(inventory, {}, source="t", effort_fraction=0.8)
    assert award.effort_topped_up
    assert sum(award.artifacts.values()) == rules.effort["min_count"]
    lazy = rules.grant(Inventory(), {}, source="t", effort_fraction=0.1)
    assert lazy.artifacts == {} and not lazy.effort_topped_up


def test_collected_artifacts_are_never_lost(rules):
    inventory = Inventory()
    rules.grant(inventory, {"jade": 3}, source="a")
    rules.grant(inventory, {}, source="b", effort_fraction=0.0)   # an aborted game
    assert inventory.counts["jade"] == 3
    assert len(inventory.history) == 2


def test_inventory_survives_a_round_trip(rules):
    inventory = Inventory()
    rules.grant(inventory, {"shell": 5, "coin": 1}, source="t")
    again = Inventory.from_dict(yaml.safe_load(yaml.safe_dump(inventory.to_dict())))
    assert again == inventory


def test_unknown_artifact_is_refused(rules):
    with pytest.raises(ValueError, match="unknown artifact types"):
        rules.grant(Inventory(), {"diamond": 1}, source="t")


@pytest.mark.parametrize("edit,key", [
    (lambda d: d["artifacts"]["shell"].update(value=0), "artifacts.shell.value"),
    (lambda d: d["tablets"].pop(), "tablets"),
    (lambda d: d["tablets"][3]["types"].update(ruby=1), "tablets[3].types"),
    (lambda d: d["bonus"].update(set_size=1), "bonus.set_size"),
    (lambda d: d["effort"].update(artifact="ruby"), "effort.artifact"),
])
def test_a_bad_rules_file_names_the_file_and_key(tmp_path, data, edit, key):
    broken = copy.deepcopy(data)
    edit(broken)
    path = tmp_path / "rewards.yaml"
    path.write_text(yaml.safe_dump(broken))
    with pytest.raises(ConfigError) as error:
        RewardRules.load(path)
    assert str(path) in str(error.value) and key in str(error.value)


def test_unparsable_rules_file(tmp_path):
    path = tmp_path / "rewards.yaml"
    path.write_text("artifacts: [unclosed\n")
    with pytest.raises(ConfigError, match="rewards.yaml"):
        RewardRules.load(path)


@pytest.mark.parametrize("data,key", [({"counts": {"shell": -1}}, "counts"), ({"tablets": "all"}, "tablets"),
                                      ({"schema": 99}, "schema"), ([1, 2], "")])
def test_a_bad_inventory_is_refused(data, key):
    with pytest.raises(ConfigError) as error:
        Inventory.from_dict(data, "inv.yaml")
    assert "inv.yaml" in str(error.value) and key in str(error.value)
