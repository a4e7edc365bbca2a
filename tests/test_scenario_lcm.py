"""The scenario's ``lcm`` section: its checks, one line per bad field, and the adapter."""

import pytest

from diagrams.adapters import inbox_params
from diagrams.errors import ScenarioError
from diagrams.scenario import SCENARIOS_DIR, Scenario, load_scenario
from systems.lcm_sensors import InboxParams

SCENE = SCENARIOS_DIR / "test_collab_6.yaml"


def test_the_inbox_defaults_are_the_scenarios():
    assert InboxParams() == inbox_params(Scenario())


def test_good_values_load():
    s = load_scenario(SCENE, ["lcm.url=memq://", "lcm.stale_after=2.0", "lcm.max_lag=0.5"])
    assert inbox_params(s) == InboxParams(stale_after=2.0, max_lag=0.5, restart_after=1.0)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("lcm.url=udp://239.255.76.67:7667", "lcm.url"),
        ("lcm.url=udpm://239.255.76.67:0", "lcm.url"),
        ("lcm.url=udpm://239.255.76.67", "lcm.url"),
        ("lcm.stale_after=0", "lcm.stale_after"),
        ("lcm.stale_after=.nan", "lcm.stale_after"),
        ("lcm.restart_after=-1", "lcm.restart_after"),
        ("lcm.reply_timeout=0", "lcm.reply_timeout"),
        ("lcm.max_lag=0.6", "lcm.max_lag"),
    ],
)
def test_a_bad_value_is_one_line_naming_its_field(override, field):
    with pytest.raises(ScenarioError) as e:
        load_scenario(SCENE, [override])
    lines = str(e.value).splitlines()
    assert len(lines) == 1 and f": {field}: " in lines[0], lines
