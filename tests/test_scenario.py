"""Scenario loading: defaults, overrides, and one test per kind of bad input."""

import dataclasses as dc

import pytest

from diagrams.scenario import (
    KERNELS,
    Hold,
    Intent,
    Oracle,
    PhaseOnly,
    Scenario,
    ScenarioError,
    Scripted,
    TurnTaking,
    load_scenario,
    uses_estimator,
    validate_scenario,
)
from systems import grid_abc


def test_default_scenario_loads_with_sixteen_cubes_and_sap(repo):
    scenario = load_scenario(repo / "scenarios/default.yaml")
    assert scenario.scene.cube_count == 16
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.plant_config.time_step == pytest.approx(1.0 / 120.0)
    assert isinstance(scenario.supervisor.method, Hold)


def test_set_override_changes_one_field_and_keeps_the_rest(repo):
    scenario = load_scenario(repo / "scenarios/default.yaml", ["human.height=1.62", "seed=7"])
    assert scenario.human.height == pytest.approx(1.62)
    assert scenario.seed == 7
    assert scenario.scene.cube_count == 16


def test_tagged_union_selects_the_method(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("supervisor:\n  method: !Scripted {grasps: [[1.0, 1, 2]]}\n")
    scenario = load_scenario(path)
    assert isinstance(scenario.supervisor.method, Scripted)
    assert scenario.supervisor.method.grasps == [[1.0, 1.0, 2.0]]


def test_turn_taking_and_intent_methods_load_with_their_defaults_and_overrides(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("supervisor:\n  method: !TurnTaking {}\n")
    method = load_scenario(path).supervisor.method
    assert isinstance(method, TurnTaking) and method.max_attempts == 3
    path.write_text("supervisor:\n  method: !Intent {threshold: 0.1}\n")
    method = load_scenario(path).supervisor.method
    assert isinstance(method, Intent)
    assert method.threshold == pytest.approx(0.1)
    assert method.likely_threshold == pytest.approx(Intent().likely_threshold)
    assert method.conflict_distance == pytest.approx(0.10)


def test_phase_only_and_oracle_have_the_intent_fields_and_need_no_estimator(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("supervisor:\n  method: !PhaseOnly {threshold: 0.1}\n")
    scenario = load_scenario(path)
    method = scenario.supervisor.method
    assert isinstance(method, PhaseOnly) and not isinstance(method, Intent)
    assert method.threshold == pytest.approx(0.1) and method.strict_box_gate is False
    assert not uses_estimator(scenario)
    path.write_text("supervisor:\n  method: !Oracle {strict_box_gate: true}\n")
    scenario = load_scenario(path)
    assert isinstance(scenario.supervisor.method, Oracle) and not uses_estimator(scenario)
    assert scenario.supervisor.method.strict_box_gate is True
    fields = [f.name for f in dc.fields(Intent)]
    assert fields == [f.name for f in dc.fields(PhaseOnly)] == [f.name for f in dc.fields(Oracle)]
    assert "strict_box_gate" in fields


def test_phase_only_and_oracle_values_are_checked_in_one_line(tmp_path):
    message = _error(tmp_path, "supervisor:\n  method: !Oracle {idle_patience: -1}\n")
    assert "supervisor.method.idle_patience: must be in" in message
    assert len(message.splitlines()) == 1
    text = "supervisor:\n  method: !PhaseOnly {threshold: 0.3, likely_threshold: 0.2}\n"
    assert "supervisor.method.threshold: must not exceed" in _error(tmp_path, text)
    message = _error(tmp_path, "supervisor:\n  method: !PhaseOnly {strict_box_gate: 3}\n")
    assert "supervisor.method.strict_box_gate" in message and len(message.splitlines()) == 1
    message = _error(tmp_path, "supervisor:\n  method: !Orakel {}\n")
    assert "did you mean '!Oracle'?" in message


def _error(tmp_path, text: str, overrides=()) -> str:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    message = str(info.value)
    assert str(path) in message or "--set" in message
    return message


def test_unknown_key_names_the_field_and_suggests_the_right_one(tmp_path):
    message = _error(tmp_path, "human:\n  heigth: 1.6\n")
    assert "human.heigth: unknown field" in message
    assert "did you mean 'height'" in message


def test_unknown_key_inside_drake_config_names_the_field(tmp_path):
    message = _error(tmp_path, "plant_config:\n  time_stepp: 0.001\n")
    assert "plant_config.time_stepp: unknown field" in message


def test_scalar_for_an_array_field_is_rejected(tmp_path):
    message = _error(tmp_path, "human:\n  base_xy: 3.0\n")
    assert "human.base_xy: expected a list of shape (2,)" in message


def test_wrong_array_length_is_rejected(tmp_path):
    message = _error(tmp_path, "robot:\n  base_xyz: [0.3, 0.0]\n")
    assert "robot.base_xyz: expected shape (3,), got 2 entries" in message


def test_wrong_type_names_the_field(tmp_path):
    message = _error(tmp_path, "scene:\n  cube_count: many\n")
    assert "scene.cube_count: expected an integer" in message


def test_absurd_height_is_rejected(tmp_path):
    message = _error(tmp_path, "human:\n  height: 3.5\n")
    assert "human.height: must be in [1.4, 2.1] m, got 3.5" in message


def test_home_posture_outside_joint_limits_is_rejected(tmp_path):
    message = _error(tmp_path, "human:\n  home_posture: [0, 0, 0, 0, 0, -1.0, 0, 0, 0]\n")
    assert "human.home_posture[5]: elbow_flexion = -1.0 is outside its limits" in message


def test_unknown_method_tag_lists_the_known_ones(tmp_path):
    message = _error(tmp_path, "supervisor:\n  method: !Intnet {}\n")
    assert "supervisor.method: unknown method '!Intnet'" in message
    assert "!Hold" in message and "!Scripted" in message


def test_overlapping_explicit_cubes_are_rejected(tmp_path):
    text = "scene:\n  cube_count: 2\n  cubes: [[-0.30, 0.0, 0.0], [-0.26, 0.0, 0.0]]\n"
    message = _error(tmp_path, text)
    assert "scene.cubes[1]: overlaps" in message
    assert "from cube 0" in message


def test_explicit_cube_outside_the_shared_region_is_rejected(tmp_path):
    text = "scene:\n  cube_count: 1\n  cubes: [[0.30, 0.0, 0.0]]\n"
    message = _error(tmp_path, text)
    assert "scene.cubes[0]: (0.300, 0.000) is outside scene.cube_region" in message


def test_explicit_cube_the_human_cannot_reach_is_rejected(tmp_path, repo):
    # The person steps back 40 cm: cubes near the robot's side are out of the hand's reach.
    text = (repo / "scenarios/test_small.yaml").read_text()
    message = _error(tmp_path, text, ["human.base_xy=[-1.0, 0.0]"])
    assert "out of the human's reach" in message
    assert "scene.cubes[" in message


def test_region_the_robot_cannot_reach_is_rejected(tmp_path):
    message = _error(tmp_path, "robot:\n  base_xyz: [0.44, 0.55, 0.0]\n")
    assert "scene.cube_region[" in message
    assert "robot's tool-down reach" in message


def test_layout_that_cannot_be_placed_says_how_much_area_there_is(tmp_path):
    message = _error(tmp_path, "scene:\n  min_edge_gap: 0.15\n")
    assert "cannot place 16 cubes" in message
    assert "shared region is 0.255 m^2" in message


def test_missing_file_is_named():
    with pytest.raises(ScenarioError, match="no_such.yaml: no such scenario file"):
        load_scenario("no_such.yaml")


def test_invalid_yaml_is_reported(tmp_path):
    message = _error(tmp_path, "scene: [unclosed\n")
    assert "not valid YAML" in message


def test_bad_override_syntax_is_reported():
    with pytest.raises(ScenarioError, match="expected KEY=VALUE"):
        load_scenario(None, ["human.height"])


def test_defaults_dataclass_matches_default_yaml(repo):
    # The default YAML spells out the defaults: loading it changes nothing that matters.
    from_file = load_scenario(repo / "scenarios/default.yaml", validate=False)
    defaults = Scenario()
    assert from_file.scene == defaults.scene
    assert from_file.human == defaults.human
    assert from_file.robot.base_xyz == defaults.robot.base_xyz


def test_unknown_key_in_intent_names_the_field_and_suggests_the_right_one(tmp_path):
    message = _error(tmp_path, "supervisor:\n  method: !Intent {treshold: 0.1}\n")
    assert "supervisor.method.treshold: unknown field (did you mean 'threshold'?)" in message


def test_intent_thresholds_out_of_order_are_rejected(tmp_path):
    text = "supervisor:\n  method: !Intent {threshold: 0.3, likely_threshold: 0.2}\n"
    message = _error(tmp_path, text)
    assert "supervisor.method.threshold: must not exceed likely_threshold (0.2), got 0.3" in message
    message = _error(tmp_path, "supervisor:\n  method: !TurnTaking {max_attempts: 0}\n")
    assert "supervisor.method.max_attempts: must be at least 1, got 0" in message


# Bad estimator settings on the Intent scenario: one line naming the field, each.
BAD_ESTIMATOR = [
    ("estimator.kernel=boxcar", "estimator.kernel: must be one of uniform, gaussian"),
    ("estimator.tolerance=0", "estimator.tolerance: must be positive"),
    ("human.height=1.62", "human.height: the surrogate was trained for a person of height 1.690"),
    ("estimator.durations=[0.6, -0.9]", "estimator.durations: must be positive durations"),
    ("estimator.durations=[0.3, 0.9]", "estimator.durations: must lie in the surrogate's trained"),
    ("estimator.nuisance_draws=0", "estimator.nuisance_draws: must be an integer in"),
    ("estimator.velocity_tolerance=-1", "estimator.velocity_tolerance: must be in"),
    ("human.hand=both", "human.hand: must be left or right"),
    ("estimator.window=0", "estimator.window: must be at least 1"),
    ("estimator.window=91", "estimator.window: must be an integer in [1, 90]"),
    ("estimator.fallback_quantile=-0.1", "estimator.fallback_quantile: must be in [0, 1]"),
    ("human.gaze_next_lead=-0.1", "human.gaze_next_lead: must be in [0, 3] s"),
    ("estimator.fallback_quantile=1.5", "estimator.fallback_quantile: must be in [0, 1]"),
    ("estimator.object_radius=0", "estimator.object_radius: must be positive"),
    ("estimator.threads=-1", "estimator.threads: must be non-negative"),
    ("estimator.prior_weights=[0, 0, 0]", "estimator.prior_weights: must be non-negative"),
    ("estimator.observation_rate_hz=60", "estimator.observation_rate_hz: must be the surrogate's"),
    ("estimator.surrogate=no/such/folder", "estimator.surrogate: "),
    ("scene.table_height=0.8", "scene.table_height: the surrogate was trained for a grasp height"),
]


@pytest.mark.parametrize(("override", "expected"), BAD_ESTIMATOR)
def test_bad_estimator_setting_is_one_line_naming_the_field(repo, override, expected):
    with pytest.raises(ScenarioError) as info:
        load_scenario(repo / "scenarios/intent.yaml", [override])
    lines = str(info.value).splitlines()
    assert len(lines) == 1, lines
    assert expected in lines[0]


def test_surrogate_coverage_is_checked_only_where_the_estimator_runs(repo):
    # The person of the README's example packs alone (no estimator) ...
    scenario = load_scenario(repo / "scenarios/solo_human.yaml", ["human.height=1.62"])
    assert scenario.human.height == pytest.approx(1.62)
    # ... but an offline estimator tool asks for the check explicitly.
    with pytest.raises(ScenarioError, match="human.height: the surrogate was trained"):
        validate_scenario(scenario, estimator=True)
    with pytest.raises(ScenarioError, match="human.height: the surrogate was trained"):
        load_scenario(repo / "scenarios/default.yaml", ["human.height=1.62"], estimator=True)


def test_surrogate_folder_without_weights_is_rejected(repo, tmp_path):
    (tmp_path / "card.json").write_text((repo / "models/surrogate/card.json").read_text())
    with pytest.raises(ScenarioError, match="estimator.surrogate: .*surrogate.pt: no such file"):
        load_scenario(repo / "scenarios/intent.yaml", [f"estimator.surrogate={tmp_path}"])
    (tmp_path / "surrogate.pt").write_bytes(b"")
    (tmp_path / "card.json").write_text("{}")
    with pytest.raises(ScenarioError, match="estimator.surrogate: .*card.json: "):
        load_scenario(repo / "scenarios/intent.yaml", [f"estimator.surrogate={tmp_path}"])


def test_kernels_are_the_estimators():
    # The schema keeps its own list so that validation imports no torch; they must agree.
    assert KERNELS == grid_abc.KERNELS


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("seed=-1", "seed: must be non-negative"),
        ("scene.box_clearance=-0.1", "scene.box_clearance: must be in [0.0, 0.3] m"),
        ("scene.box_xy=[2.0, 0.0]", "scene.box_xy: the box's centre must lie on the table"),
        ("human.base_xy=[0.0, 0.0]", "human.base_xy: the person stands beside the table"),
        ("robot.base_xyz=[0.3, 0.0, 1.0]", "robot.base_xyz: the base must stand on the table"),
        ("safety.reaction_time=-1", "safety.reaction_time: must be in [0.0, 5.0]"),
        ("human.mind_change_rate=1.5", "human.mind_change_rate: must be in [0.0, 1.0], got 1.5"),
        (
            "human.mind_change_fraction=[0.8, 0.2]",
            "human.mind_change_fraction: must be [low, high]",
        ),
        (
            "human.mind_change_fraction=[0.0, 0.5]",
            "human.mind_change_fraction: must be [low, high]",
        ),
        ("visualization.publish_period=0", "visualization.publish_period: must be positive"),
        ("supervisor.method=!TurnTaking {idle_patience: -1}", "method.idle_patience: must be in"),
        ("plant_config.contact_model=pointy", "plant_config.contact_model: Unknown contact_model"),
        ("plant_config.stiction_tolerance=0", "plant_config.stiction_tolerance: must be positive"),
        ("simulator_config.integration_scheme=rk9", "simulator_config.integration_scheme: must"),
        ("simulator_config.accuracy=0", "simulator_config.accuracy: must be positive"),
        ("simulator_config.target_realtime_rate=-1", "target_realtime_rate: must be non-negative"),
        ("simulator_config.start_time=1", "simulator_config.start_time: must be 0"),
    ],
)
def test_bad_value_in_any_section_is_one_line_naming_the_field(override, expected):
    with pytest.raises(ScenarioError) as info:
        load_scenario(None, [override])
    lines = str(info.value).splitlines()
    assert len(lines) == 1, lines
    assert expected in lines[0]


def test_scenario_error_is_the_errors_modules():
    from diagrams import errors

    assert ScenarioError is errors.ScenarioError


def test_a_byte_order_mark_and_yaml_1_2_numbers_are_read(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes("\ufeffhuman: {height: 175e-2}\nduration: 1.5E+1\n".encode())
    scenario = load_scenario(path, ["scene.cube_mass=5e-2"], validate=False)
    assert scenario.human.height == 1.75
    assert scenario.duration == 15.0
    assert scenario.scene.cube_mass == 0.05


def test_anchors_and_merge_keys_within_the_limits_still_load(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "perception: {gaze_bias_deg: &pair [0.5, 0.9], object_confidence: *pair}\n"
        "human: {gaze_lead: *pair}\n"
        "robot: {<<: {tcp_speed: 0.5}, grasp_dwell: 0.3}\n"
    )
    scenario = load_scenario(path, validate=False)
    assert scenario.human.gaze_lead == scenario.perception.object_confidence == [0.5, 0.9]
    assert (scenario.robot.tcp_speed, scenario.robot.grasp_dwell) == (0.5, 0.3)


def test_a_value_in_an_error_is_shown_short_however_large(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("scene: {cubes: [[" + ", ".join(["1"] * 50_000) + "]]}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, validate=False)
    lines = str(info.value).splitlines()
    assert len(lines) == 1
    assert (
        "scene.cubes[0]: expected shape (3,), got 50000 entries [1, 1, 1, 1, 1, 1, ...]" in lines[0]
    )
    assert len(lines[0]) < 200


def test_the_default_box_fits_and_one_half_over_the_edge_does_not():
    validate_scenario(load_scenario(None, validate=False), check_reach=False)
    with pytest.raises(
        ScenarioError, match=r"scene\.box_xy: the box overhangs the table by 0\.138"
    ):
        load_scenario(None, ["scene.box_xy=[-0.05, 0.6]"])
