"""The robot's controller core without a Simulator: the trapezoid, the differential-IK tracking
(reach, tool down, joint and speed limits), the speed scale and the command protocol."""

import math
from pathlib import Path

import numpy as np
import pytest

from diagrams import adapters
from diagrams.layout import robot_base_pose
from diagrams.scenario import load_scenario
from systems import packing_task as task
from systems.rates import CONTROL_PERIOD
from systems.ur5e_differential_ik import (
    MODE_NAMES,
    MODE_PHASE,
    ArmKinematics,
    MotionLimits,
    PickPlaceController,
    nearest_equivalent,
    segment_duration,
    tool_yaw,
    trapezoid_step,
)

REPO = Path(__file__).resolve().parents[1]
DT = CONTROL_PERIOD


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(REPO / "scenarios/test_small.yaml")


@pytest.fixture(scope="module")
def controller(scenario):
    box = adapters.box_region(scenario)
    kinematics = ArmKinematics(robot_base_pose(scenario), scenario.robot.home_posture, DT)
    return PickPlaceController(
        kinematics, scenario.robot.home_posture, box, 4, scenario.scene.cube_size, MotionLimits()
    )


def _poses(scenario) -> np.ndarray:
    z = scenario.scene.cube_size / 2
    return np.array([[x, y, z, yaw] for x, y, yaw in scenario.scene.cubes])


class KinematicRun:
    """Steps the controller with an ideal gripper: a commanded grasp closes when the TCP is
    within 3 cm of the cube, the held cube follows the TCP, a released one lands in its slot."""

    def __init__(self, controller, poses, scale=1.0):
        self.c = controller
        self.poses = poses.copy()
        self.x = controller.initial_state(controller.home)
        self.t = 0.0
        self.attached = -1
        self.scale = scale
        self.log = []  # (t, mode, q, v, tcp pose)

    def step(self, command):
        self.t = round(self.t + DT, 9)
        self.x = self.c.update(
            self.x, self.t, command, self.poses.ravel(), self.attached, self.scale
        )
        q = self.x[0:6].copy()
        X = self.c.kin.tcp_pose(q)
        grasp = self.c.grasp_command(self.x)
        if grasp >= 0 and self.attached < 0:
            if np.linalg.norm(X.translation() - self.poses[grasp, :3]) < 0.03:
                self.attached = grasp
                self.offset = self.poses[grasp, 3] - tool_yaw(X.rotation())
        elif grasp < 0 and self.attached >= 0:
            self.poses[self.attached, 2] = self.c.box.floor_z + self.c.cube_size / 2
            self.attached = -1
        if self.attached >= 0:
            self.poses[self.attached, :3] = X.translation()
            self.poses[self.attached, 3] = tool_yaw(X.rotation()) + self.offset
        self.log.append((self.t, self.c.mode(self.x), q, self.x[6:12].copy(), X))

    def run_until(self, command, predicate, limit=10.0):
        while self.t < limit:
            self.step(command)
            if predicate(self):
                return
        raise AssertionError(f"not reached by t = {limit}: mode {self.c.mode(self.x)}")


def test_trapezoid_keeps_speed_and_acceleration_limits_and_stops_exactly_at_the_end():
    s, v, speeds = 0.0, 0.0, [0.0]
    for _ in range(1000):
        s, v = trapezoid_step(s, v, 0.5, 1.0, 4.0, DT)
        speeds.append(v)
        if s == 0.5 and v == 0.0:
            break
    assert s == 0.5 and v == 0.0
    assert max(speeds) <= 1.0 + 1e-12
    assert np.max(np.abs(np.diff(speeds))) <= 4.0 * DT + 1e-12
    # It takes the continuous-time duration to within two steps.
    moving = len(speeds) - 2  # steps with motion, less the start and the final stop
    assert moving * DT == pytest.approx(segment_duration(0.5, 1.0, 4.0), abs=2 * DT)


def test_nearest_equivalent_yaw_is_within_45_degrees_and_a_quarter_turn_apart():
    for angle, ref in [(0.1, 1.6), (-2.9, 0.2), (3.0, -3.0)]:
        e = nearest_equivalent(angle, ref)
        assert abs(e - ref) <= math.pi / 4 + 1e-12
        assert (e - angle) / (math.pi / 2) == pytest.approx(round((e - angle) / (math.pi / 2)))


@pytest.mark.parametrize("cube", [0, 1, 2, 3])
def test_ik_reaches_the_grasp_pose_within_5mm_tool_down_inside_joint_and_speed_limits(
    controller, scenario, cube
):
    run = KinematicRun(controller, _poses(scenario))
    run.run_until(np.array([task.PICK, cube]), lambda r: r.c.mode(r.x) == "close")
    X = run.log[-1][4]
    target = run.poses[cube]
    assert np.linalg.norm(X.translation() - target[:3]) < 0.005
    tilt = math.acos(min(1.0, -X.rotation().matrix()[2, 2]))
    assert tilt < 0.01  # the tool points down
    yaw_error = tool_yaw(X.rotation()) - nearest_equivalent(target[3], tool_yaw(X.rotation()))
    assert abs(yaw_error) < 0.02  # the tool is square to the cube
    q = np.array([entry[2] for entry in run.log])
    v = np.array([entry[3] for entry in run.log])
    kin = controller.kin
    assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
    assert np.max(np.abs(v) / kin.velocity_limit) <= 1.0 + 1e-9
    p = np.array([entry[4].translation() for entry in run.log])
    tcp_speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    assert tcp_speed.max() <= controller.limits.tcp_speed * (1 + 1e-3)
    assert tcp_speed.max() > 0.5 * controller.limits.tcp_speed  # it really moved fast
    # The TCP's acceleration (second differences of its 10 ms samples) stays near the limit;
    # without the joint-speed-aware profile the IK's clipping gave spikes of 20-45 m/s^2.
    tcp_accel = np.linalg.norm(np.diff(np.diff(p, axis=0), axis=0), axis=1) / DT**2
    assert tcp_accel.max() <= 1.5 * controller.limits.tcp_acceleration
    # The profile plans within the margin of the joint speed limits, so the QP never clips.
    assert np.max(np.abs(v) / kin.velocity_limit) <= controller.limits.joint_speed_margin + 0.05
    # Tool down all the way.
    tilts = [math.acos(min(1.0, -e[4].rotation().matrix()[2, 2])) for e in run.log]
    assert max(tilts) < 0.02


def test_a_full_cycle_places_the_cube_square_in_a_free_slot_and_returns_home(controller, scenario):
    run = KinematicRun(controller, _poses(scenario))
    command = np.array([task.PICK_AND_PLACE, 1])
    run.run_until(command, lambda r: r.c.mode(r.x) == "idle" and r.t > 0.1)
    placed = run.poses[1]
    assert controller.box.contains(placed[None, :3])[0]
    assert np.min(np.linalg.norm(controller.slots[:, :2] - placed[:2], axis=1)) < 0.005
    assert abs(placed[3] - nearest_equivalent(controller.box.yaw, placed[3])) < 0.02
    np.testing.assert_allclose(run.x[0:6], controller.home, atol=0.02)
    np.testing.assert_allclose(run.log[-1][4].translation(), controller.p_home, atol=0.002)
    # The phases come in the task's order.
    phases = [task.PHASE_NAMES[p] for p in _phase_sequence(controller, run)]
    assert phases == ["reach", "grasp", "transport", "release", "retreat", "idle"]


def _phase_sequence(controller, run):
    seq = []
    for entry in run.log:
        phase = MODE_PHASE[MODE_NAMES.index(entry[1])]
        if not seq or seq[-1] != phase:
            seq.append(phase)
    return seq


def test_speed_scale_limits_the_tcp_speed_and_zero_stops_the_robot(controller, scenario):
    half = KinematicRun(controller, _poses(scenario), scale=0.5)
    half.run_until(np.array([task.PICK, 0]), lambda r: r.c.mode(r.x) == "close")
    p = np.array([e[4].translation() for e in half.log])
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() / DT <= 0.5 * 1.01
    stopped = KinematicRun(controller, _poses(scenario))
    command = np.array([task.PICK, 0])
    for _ in range(30):
        stopped.step(command)
    stopped.scale = 0.0
    for _ in range(60):  # braking from 1 m/s: 24 ms, then 5 m/s^2 for about 0.2 s
        stopped.step(command)
    before = stopped.log[-1][4].translation()
    for _ in range(50):
        stopped.step(command)
    assert np.linalg.norm(stopped.log[-1][4].translation() - before) < 1e-6
    assert stopped.c.mode(stopped.x) == "to_pregrasp"


def test_pick_waits_holding_until_pick_and_place_and_a_repeated_command_is_not_restarted(
    controller, scenario
):
    run = KinematicRun(controller, _poses(scenario))
    run.run_until(np.array([task.PICK, 2]), lambda r: r.c.mode(r.x) == "hold")
    status = controller.status(run.x, run.attached)
    assert status[task.STATUS_WAITING] == 1 and status[task.STATUS_HELD] == 2
    for _ in range(50):  # it keeps holding
        run.step(np.array([task.PICK, 2]))
    assert run.c.mode(run.x) == "hold"
    command = np.array([task.PICK_AND_PLACE, 2])
    run.run_until(command, lambda r: r.c.mode(r.x) == "idle")
    assert controller.box.contains(run.poses[2:3, :3])[0]
    for _ in range(20):  # the same command again starts nothing
        run.step(command)
    assert run.c.mode(run.x) == "idle"
    run.step(np.array([task.NONE, -1]))
    run.step(command)  # after NONE, the same command is a new one
    assert run.c.mode(run.x) == "to_pregrasp"


def test_abort_before_the_grasp_returns_home_without_the_cube(controller, scenario):
    run = KinematicRun(controller, _poses(scenario))
    run.run_until(np.array([task.PICK_AND_PLACE, 3]), lambda r: r.c.mode(r.x) == "descend")
    start = run.poses[3].copy()
    run.run_until(np.array([task.ABORT, 3]), lambda r: r.c.mode(r.x) == "idle")
    assert run.attached == -1
    np.testing.assert_allclose(run.poses[3], start)
    np.testing.assert_allclose(run.log[-1][4].translation(), controller.p_home, atol=0.002)


def _tcp_path(run) -> np.ndarray:
    return np.array([entry[4].translation() for entry in run.log])


def _steps_in(run, mode: str) -> int:
    return sum(1 for entry in run.log if entry[1] == mode)


def test_half_scale_caps_the_speed_on_the_same_path(controller, scenario):
    runs = {}
    for scale in (1.0, 0.5):
        run = KinematicRun(controller, _poses(scenario), scale=scale)
        run.run_until(np.array([task.PICK, 0]), lambda r: r.c.mode(r.x) == "descend")
        runs[scale] = run
    full, half = runs[1.0], runs[0.5]
    speed = {k: np.linalg.norm(np.diff(_tcp_path(r), axis=0), axis=1) / DT for k, r in runs.items()}
    assert speed[0.5].max() == pytest.approx(0.5, rel=0.02)
    assert speed[1.0].max() > 0.9
    assert _steps_in(half, "to_pregrasp") > 1.5 * _steps_in(full, "to_pregrasp")
    np.testing.assert_allclose(_tcp_path(half)[-1], _tcp_path(full)[-1], atol=0.002)


def test_trapezoid_brakes_to_the_cap_after_the_delay_at_the_braking_deceleration():
    v0, a, dt = 0.98, 2.0, DT
    s, v = 0.0, v0
    s, v = trapezoid_step(s, v, 10.0, 1.0, 4.5, dt, cap=0.0, brake=0.0)  # the braking delay
    assert v == pytest.approx(v0)
    steps = 0
    while v > 0:
        s, v = trapezoid_step(s, v, 10.0, 1.0, 4.5, dt, cap=0.0, brake=a)
        steps += 1
    assert steps == math.ceil(v0 / (a * dt))  # v falls by a dt a step
    # The distance is the model's v0 dt + v0^2 / (2 a) to within one step's travel.
    assert s == pytest.approx(v0 * dt + v0**2 / (2 * a), abs=v0 * dt)
    # A cap above the speed changes nothing; one below the speed is approached, not undershot.
    assert trapezoid_step(0.0, 0.5, 10.0, 1.0, 4.5, dt, cap=0.8, brake=a)[1] == 0.5 + 4.5 * dt
    assert trapezoid_step(0.0, 0.5, 10.0, 1.0, 4.5, dt, cap=0.49, brake=a)[1] == 0.49


def test_a_stop_brakes_along_the_path_over_the_models_stopping_distance_and_resumes(
    controller, scenario
):
    lim = controller.limits
    command = np.array([task.PICK, 0])
    reference = KinematicRun(controller, _poses(scenario))
    reference.run_until(command, lambda r: r.c.mode(r.x) == "descend")
    run = KinematicRun(controller, _poses(scenario))
    for _ in range(25):  # mid-segment, at the top speed
        run.step(command)
    v0 = run.x[23]  # the path speed (the state's _SDOT)
    assert v0 == pytest.approx(0.98, abs=0.01)
    start = _tcp_path(run)[-1]
    run.scale = 0.0
    for _ in range(70):  # 24 ms, then about 0.2 s braking at 5 m/s^2
        run.step(command)
    travelled = np.linalg.norm(_tcp_path(run)[-1] - start)
    model = v0 * lim.braking_delay + v0**2 / (2 * lim.braking_deceleration)
    assert travelled == pytest.approx(model, abs=0.015)  # within a 10 ms control step or so
    speeds = np.linalg.norm(np.diff(_tcp_path(run)[-71:], axis=0), axis=1) / DT
    assert np.max(-np.diff(speeds[5:])) / DT < 1.2 * lim.braking_deceleration
    frozen = _tcp_path(run)[-1]
    for _ in range(60):  # stopped: the tool stays put and the segment waits
        run.step(command)
    np.testing.assert_allclose(_tcp_path(run)[-60:], np.tile(frozen, (60, 1)), atol=1e-7)
    assert run.c.mode(run.x) == "to_pregrasp"
    run.scale = 1.0
    resumed = len(run.log)
    run.run_until(command, lambda r: r.c.mode(r.x) == "descend")
    path = _tcp_path(run)
    # It arrives where the uninterrupted run arrived, along the same straight segment ...
    np.testing.assert_allclose(path[-1], _tcp_path(reference)[-1], atol=0.002)
    p0, p1 = _tcp_path(reference)[0], _tcp_path(reference)[-1]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    off_line = path - p0 - np.outer((path - p0) @ u, u)
    assert np.max(np.linalg.norm(off_line, axis=1)) < 0.005
    # ... and re-accelerates smoothly, at about tcp_acceleration (4.5 m/s^2) at most.
    speeds = np.linalg.norm(np.diff(path[resumed - 1 :], axis=0), axis=1) / DT
    assert np.max(np.diff(speeds)) / DT < 1.5 * 4.5


def test_on_target_the_arm_is_given_the_qp_s_answer_zero_without_solving(controller):
    """Idle at home (and stopped by the safety scale) the commanded velocities are exactly zero;
    the IK's QP asked for the same (zero) step agrees to rounding."""
    x = controller.initial_state(controller.home)
    poses = np.zeros((4, 4))
    for scale in (1.0, 0.0):
        x_new = controller.update(x, DT, np.array([task.NONE, -1.0]), poses.ravel(), -1, scale)
        assert np.array_equal(x_new[6:12], np.zeros(6))
    X = controller.kin.tcp_pose(controller.home)
    qp = controller.kin.step(controller.home, X.translation(), tool_yaw(X.rotation()))
    assert np.abs(qp).max() < 1e-9
    # Off target by more than the threshold, the QP runs and moves the arm.
    x_off = x.copy()
    x_off[15:18] += [0.0, 0.0, 0.01]  # the segment end 1 cm above
    x_off[12:15] = x_off[15:18]
    moved = controller.update(x_off, DT, np.array([task.NONE, -1.0]), poses.ravel(), -1, 1.0)
    assert np.abs(moved[6:12]).max() > 1e-3


def test_tcp_speed_is_the_commanded_path_speed(controller, scenario):
    run = KinematicRun(controller, _poses(scenario))
    assert controller.tcp_speed(run.x) == 0.0  # idle
    for _ in range(25):
        run.step(np.array([task.PICK, 0]))
    measured = np.linalg.norm(_tcp_path(run)[-1] - _tcp_path(run)[-2]) / DT
    assert controller.tcp_speed(run.x) == pytest.approx(measured, rel=0.05)
