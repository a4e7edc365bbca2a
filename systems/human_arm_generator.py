"""The human-arm generator: the paper's eqs. 1-3 as a plain core and as a LeafSystem.

A task-space PID on the error to a hand reference x_des(t), plus an obstacle repulsion, mapped to
the 9 joints by a damped pseudo-inverse of the hand's translational Jacobian with a nullspace
pull towards a natural posture theta_sec:

    e = x_des - x
    x_dot = v_ff + Kp e + Ki int(e) + Kd de/dt + sum_obstacles v_rep
    theta_dot = J^+ x_dot + (I - J^+ J) Kn (theta_sec - theta),   J^+ = J^T (J J^T + lambda^2 I)^-1

integrated kinematically (explicit Euler) at ``substeps`` x 30 Hz (120 Hz by default). Joint
speeds are scaled down together to respect the speed limits, then each joint is clipped so the
position limits hold. J comes from Drake's ``CalcJacobianTranslationalVelocity`` on an arm-only
plant (the person's base at the origin): the core works in the **base frame**.

Repulsion (Khatib 1986): each obstacle point o acts only within the influence distance rho_0,

    v_rep = Krep rho_0^2 (1/rho - 1/rho_0) (x - o) / rho,    rho = |x - o| < rho_0,

zero and continuous at rho_0 and unbounded as rho -> 0 (so the hand cannot pass through); near
rho_0 it is about Krep (rho_0 - rho), the paper's linear Krep (x - x_obj) law with units of 1/s,
but it vanishes away from the obstacle instead of growing with the distance (which can run away).

The reference. A fixed target (the paper's step, ``reference_kind="step"``) makes the hand
fastest at t = 0, unlike a person. A plain minimum-jerk ramp (``"min_jerk"``, Flash & Hogan
1985) is bell-shaped but symmetric: its speed peaks at 50 % of the movement on a straight line.
People's reach-to-grasp speed peaks earlier, at about 35-45 %, with a long slow approach, and
the hand lifts on the way; a generator that peaks late reads a person's early speed peak and
lift as a farther target. The default (``"human_like"``) is therefore a time-warped minimum jerk
with a lift,

    s(tau) = MJ(tau^gamma),   x_des = start + s (target - start) + lift sin^2(pi s) z_base,

with tau = t / duration, gamma = :data:`HUMAN_LIKE_GAMMA` = 0.8 (speed peak at 39 % of the
duration, inside 35-45 %) and lift = :data:`HUMAN_LIKE_LIFT` = 0.06 m (the middle of the 3-10 cm
lifts of people's reaches). Both were checked on tuning seeds (500+), never on the intent
evaluation's seeds or against its motion model's parameters. Each reference is given with its
velocity as the feed-forward v_ff, so the PID only corrects the tracking residual. The duration
is the nuisance parameter (see ``diagrams/dataset.py`` for its range).

One reach: 3 s at 30 Hz = a (90, 3) hand trajectory; sample k is the hand at t = k / 30 s,
sample 0 the start.

.. pydrake_system::
    name: HumanArmGenerator
    input_ports:
    - hand_reference
    - hand_reference_velocity (optional: zero)
    - arm_state
    - obstacle_points (optional: none)
    - obstacle_mask (optional: all rows used)
    output_ports:
    - desired_state
    - hand_position
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numba
import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from models import human_model
from systems.rates import OBSERVATION_RATE
from systems.reach_nuisance import CORRECTION_ONSET, gamma_for_peak

SAMPLE_RATE = OBSERVATION_RATE  # Hz: a reach is sampled at the observations' rate
HORIZON = 3.0  # s
N_SAMPLES = round(HORIZON * SAMPLE_RATE)  # 90
N_JOINTS = len(human_model.HUMAN_JOINTS)
REFERENCES = ("human_like", "min_jerk", "step")
DEFAULT_REFERENCE = "human_like"
#: Time warp of the human-like reference: s = MJ(tau^0.8) peaks at 39 % of the duration
#: (reach-to-grasp speed peaks at about 35-45 % of the movement).
HUMAN_LIKE_GAMMA = 0.8
#: Vertical lift of the human-like reference at mid-path, m.
HUMAN_LIKE_LIFT = 0.06


@dc.dataclass(frozen=True)
class GeneratorParams:
    """Gains and settings of the generator (the paper's gains are the defaults)."""

    kp: float = 6.0  # 1/s
    ki: float = 0.01  # 1/s^2
    kd: float = 0.1  # dimensionless
    krep: float = 8.5  # 1/s
    influence_distance: float = 0.15  # rho_0, m
    damping: float = 0.02  # lambda of the damped pseudo-inverse, m
    k_null: float = 1.0  # nullspace pull towards theta_sec, 1/s
    substeps: int = 4  # integration steps per 30 Hz sample (120 Hz)
    # Joint weights of the weighted pseudo-inverse (HUMAN_JOINTS order): the trunk costs more,
    # so the arm does most of the reach and the trunk only helps, as people do.
    joint_weights: tuple[float, ...] = (4.0, 4.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)

    @property
    def time_step(self) -> float:
        return 1.0 / (SAMPLE_RATE * self.substeps)


def minimum_jerk(start, target, duration: float, times) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk ramp from ``start`` to ``target`` over ``duration`` s at ``times``.

    Returns positions and velocities, each (len(times), 3); constant at the target afterwards.
    """
    start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
    tau = np.clip(np.asarray(times, dtype=float) / duration, 0.0, 1.0)[:, None]
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    return start + s * (target - start), ds * (target - start)


def step_reference(start, target, times) -> tuple[np.ndarray, np.ndarray]:
    """The paper's fixed target: x_des = target from t = 0, no feed-forward."""
    n = len(np.asarray(times))
    return np.tile(np.asarray(target, dtype=float), (n, 1)), np.zeros((n, 3))


def human_like(
    start,
    target,
    duration: float,
    times,
    gamma: float = HUMAN_LIKE_GAMMA,
    lift: float = HUMAN_LIKE_LIFT,
    bow: float = 0.0,
    correction: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Time-warped minimum jerk with a lift, a lateral bow and a corrective submovement.

    ``s = MJ(tau^gamma)``, ``tau = t / duration``; with ``e`` the unit vector from the start to
    the target, ``n`` the horizontal unit vector to its left and ``P = target + correction e``
    (the primary submovement's end),

        x = start + s (P - start) + lift sin^2(pi s) z + 4 bow s (1 - s) n
            - correction e MJ((tau - c) / (1 - c)),   c = CORRECTION_ONSET,

    so the hand ends at the target. gamma < 1 moves the speed peak before mid-movement (0.8:
    39 %); gamma = 1 and lift = bow = correction = 0 give :func:`minimum_jerk`. z is the frame's
    third axis (up in the person's base frame). Returns positions and velocities, each
    (len(times), 3); constant at the target from t = duration.
    """
    start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
    t = np.asarray(times, dtype=float)
    tau = np.clip(t / duration, 0.0, 1.0)
    u = tau**gamma
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    # ds/dt = MJ'(u) du/dt with du/dt = gamma tau^(gamma - 1) / duration (finite for tau > 0).
    moving = (tau > 0.0) & (tau < 1.0)
    du = np.zeros_like(tau)
    du[moving] = gamma * tau[moving] ** (gamma - 1.0) / duration
    ds = 30.0 * u**2 * (1.0 - u) ** 2 * du
    delta = target - start
    length = float(np.linalg.norm(delta))
    e = delta / length if length > 1e-9 else np.zeros(3)
    left = np.array([-delta[1], delta[0], 0.0])
    n = left / np.linalg.norm(left) if np.linalg.norm(left) > 1e-9 else np.zeros(3)
    aim = target + correction * e
    x = start + s[:, None] * (aim - start)
    v = ds[:, None] * (aim - start)
    x[:, 2] += lift * np.sin(np.pi * s) ** 2
    v[:, 2] += lift * np.pi * np.sin(2.0 * np.pi * s) * ds
    x += (4.0 * bow * s * (1.0 - s))[:, None] * n
    v += (4.0 * bow * (1.0 - 2.0 * s) * ds)[:, None] * n
    if correction != 0.0:
        c = CORRECTION_ONSET
        sigma = np.clip((tau - c) / (1.0 - c), 0.0, 1.0)
        m = sigma**3 * (10.0 - 15.0 * sigma + 6.0 * sigma**2)
        dm = 30.0 * sigma**2 * (1.0 - sigma) ** 2 / ((1.0 - c) * duration)
        x -= (correction * m)[:, None] * e
        v -= (correction * dm)[:, None] * e
    return x, v


def shaped(start, target, duration: float, times, shape) -> tuple[np.ndarray, np.ndarray]:
    """:func:`human_like` with the nuisances ``shape`` = (peak_fraction, lift, bow, correction)
    (:data:`systems.reach_nuisance.SHAPE_NAMES`)."""
    peak, lift, bow, correction = (float(v) for v in shape)
    return human_like(
        start, target, duration, times, float(gamma_for_peak(peak)), lift, bow, correction
    )


def reference(kind: str, start, target, duration: float, times, shape=None):
    """Positions and velocities of a ``"human_like"``, ``"min_jerk"`` or ``"step"`` reference.

    ``shape``: the human-like reference's nuisances (peak_fraction, lift, bow, correction);
    None: gamma :data:`HUMAN_LIKE_GAMMA`, lift :data:`HUMAN_LIKE_LIFT`, no bow or correction.
    """
    if kind == "human_like":
        if shape is not None:
            return shaped(start, target, duration, times, shape)
        return human_like(start, target, duration, times)
    if shape is not None:
        raise ValueError(f"a {kind!r} reference takes no shape nuisances")
    if kind == "min_jerk":
        return minimum_jerk(start, target, duration, times)
    if kind == "step":
        return step_reference(start, target, times)
    raise ValueError(f"reference must be one of {REFERENCES}, got {kind!r}")


def reference_parameters(kind: str) -> dict:
    """The parameters of a reference kind (recorded with a dataset)."""
    if kind == "human_like":
        return {"kind": kind, "gamma": HUMAN_LIKE_GAMMA, "lift": HUMAN_LIKE_LIFT}
    if kind in REFERENCES:
        return {"kind": kind}
    raise ValueError(f"reference must be one of {REFERENCES}, got {kind!r}")


def repulsion(x, obstacles, krep: float, rho0: float) -> np.ndarray:
    """Sum of the Khatib-style repulsive velocities of obstacle points (M, 3) on the hand at x."""
    x = np.asarray(x, dtype=float).reshape(3)
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    out = np.zeros(3)
    _add_repulsion(x, obstacles, float(krep), float(rho0), out)
    return out


# ------------------------------------------------------------------- compiled kernels (numba)
# One integration step's arithmetic, element by element: compiled it takes a few microseconds
# instead of some 30-50 us of numpy calls on 3- and 9-vectors. The 3x3 solve is Gaussian
# elimination with partial pivoting (LAPACK's method), equal to np.linalg.solve to rounding.


@numba.njit(cache=True, nogil=True)
def _add_repulsion(x, obstacles, krep, rho0, out):  # pragma: no cover (compiled)
    """out += the repulsion of :func:`repulsion` (rows with rho >= rho0 add nothing)."""
    for k in range(obstacles.shape[0]):
        d0, d1, d2 = x[0] - obstacles[k, 0], x[1] - obstacles[k, 1], x[2] - obstacles[k, 2]
        rho = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if rho < rho0:
            r = max(rho, 1e-6)
            gain = krep * rho0 * rho0 * (1.0 / r - 1.0 / rho0) / r
            out[0] += gain * d0
            out[1] += gain * d1
            out[2] += gain * d2


@numba.njit(cache=True, nogil=True)
def _solve3(A, b):  # pragma: no cover (compiled)
    """x with A x = b for a 3x3 A, by Gaussian elimination with partial pivoting (A, b kept)."""
    M = A.copy()
    y = b.copy()
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(M[i, k]) > abs(M[p, k]):
                p = i
        if p != k:
            for j in range(3):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            y[k], y[p] = y[p], y[k]
        for i in range(k + 1, 3):
            f = M[i, k] / M[k, k]
            for j in range(k + 1, 3):
                M[i, j] -= f * M[k, j]
            y[i] -= f * y[k]
    for k in range(2, -1, -1):
        s = y[k]
        for j in range(k + 1, 3):
            s -= M[k, j] * y[j]
        y[k] = s / M[k, k]
    return y


@numba.njit(cache=True, nogil=True)
def _task_residual(J, x_dot, v):  # pragma: no cover (compiled)
    """x_dot - J v (3,), each row's dot product summed in joint order."""
    r = np.empty(3)
    for i in range(3):
        s = 0.0
        for j in range(J.shape[1]):
            s += J[i, j] * v[j]
        r[i] = x_dot[i] - s
    return r


@numba.njit(cache=True, nogil=True)
def _resolve(J, x_dot, d, inv_weights, damping2):  # pragma: no cover (compiled)
    """theta_dot = d + W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 (x_dot - J d)."""
    n = J.shape[1]
    A = np.empty((3, 3))
    r = _task_residual(J, x_dot, d)
    for i in range(3):
        for k in range(3):
            s = 0.0
            for j in range(n):
                s += J[i, j] * inv_weights[j] * J[k, j]
            A[i, k] = s + damping2 if i == k else s
    y = _solve3(A, r)
    out = np.empty(n)
    for j in range(n):
        w = inv_weights[j]
        out[j] = d[j] + (J[0, j] * w * y[0] + J[1, j] * w * y[1] + J[2, j] * w * y[2])
    return out


@numba.njit(cache=True, nogil=True)
def _clip(qdot, lo, hi):  # pragma: no cover (compiled)
    """min(max(qdot, lo), hi) per joint, and which joints it changed."""
    n = qdot.shape[0]
    bounded = np.empty(n)
    changed = np.zeros(n, dtype=np.bool_)
    for j in range(n):
        v = lo[j] if lo[j] > qdot[j] else qdot[j]
        v = hi[j] if hi[j] < v else v
        bounded[j] = v
        changed[j] = v != qdot[j]
    return bounded, changed


@numba.njit(cache=True, nogil=True)
def _step_kernel(  # pragma: no cover (compiled)
    q,
    x,
    J,
    x_des,
    v_ff,
    integral,
    e_prev,
    has_prev,
    obstacles,
    k_null,
    theta_sec,
    inv_weights,
    limits,
    dt,
    c_e,
    c_prev,
    ki,
    krep,
    rho0,
    damping2,
    out,
):
    """The arithmetic of :meth:`HumanArmCore.step` after the kinematics (x, J at q).

    ``limits`` rows: lower / dt, upper / dt (position limits as speeds), speed limits.
    Writes [q_next (n), theta_dot (n), integral_next (3), e (3)] into ``out``.
    """
    n = J.shape[1]
    if q.shape[0] != n or theta_sec.shape[0] != n:
        raise ValueError("q and theta_sec need one entry per joint")
    if x_des.shape[0] != 3 or v_ff.shape[0] != 3 or integral.shape[0] != 3:
        raise ValueError("x_des, v_ff and integral need 3 entries")
    if e_prev.shape[0] != 3 or out.shape[0] != 2 * n + 6:
        raise ValueError("e_prev needs 3 entries and out 2 n_joints + 6")
    x_dot = np.empty(3)
    for i in range(3):
        e = x_des[i] - x[i]
        integral_next = integral[i] + e * dt
        prev = e_prev[i] if has_prev else e
        # v_ff + Kp e + Ki int(e) + Kd (e - e_prev) / dt, with the constants folded.
        x_dot[i] = v_ff[i] + c_e * e + ki * integral_next - c_prev * prev
        out[2 * n + i] = integral_next
        out[2 * n + 3 + i] = e
    if obstacles.shape[0] > 0:
        rep = np.zeros(3)
        _add_repulsion(x, obstacles, krep, rho0, rep)
        for i in range(3):
            x_dot[i] = x_dot[i] + rep[i]
    d = np.empty(n)
    lo = np.empty(n)
    hi = np.empty(n)
    rate = 1.0 / dt
    for j in range(n):
        d[j] = k_null * (theta_sec[j] - q[j])
        q_dt = q[j] * rate
        lo[j] = max(limits[0, j] - q_dt, -limits[2, j])
        hi[j] = min(limits[1, j] - q_dt, limits[2, j])
    qdot = _resolve(J, x_dot, d, inv_weights, damping2)
    bounded, held = _clip(qdot, lo, hi)
    if held.any():
        # Held joints sit at their bound; the rest of the task velocity goes to the others.
        for _ in range(n):
            q_held = np.where(held, bounded, 0.0)
            rest = _task_residual(J, x_dot, q_held)
            qdot = q_held + _resolve(
                J, rest, np.where(held, 0.0, d), np.where(held, 0.0, inv_weights), damping2
            )
            bounded, changed = _clip(qdot, lo, hi)
            if not changed.any():
                break
            held |= changed
    for j in range(n):
        out[j] = q[j] + bounded[j] * dt
        out[n + j] = bounded[j]


@numba.njit(cache=True, nogil=True)
def _rotate_into(R, a, b, c, out, row):  # pragma: no cover (compiled)
    """out[row] = R [a, b, c]."""
    for i in range(3):
        out[row, i] = R[i, 0] * a + R[i, 1] * b + R[i, 2] * c


@numba.njit(cache=True, nogil=True)
def _inputs_to_base(R_BW, p_WB, x_des_W, v_ff_W, points_W, used, out):  # pragma: no cover
    """The generator's world-frame inputs in the base frame, in one compiled call per step.

    out[0] = R_BW (x_des_W - p_WB), out[1] = R_BW v_ff_W, and from out[2] on, in order, the
    obstacle points (rows of the stacked ``points_W``) whose ``used`` > 0.5, R_BW (p - p_WB).
    Returns how many obstacle rows were written.
    """
    x, p = x_des_W, p_WB
    _rotate_into(R_BW, x[0] - p[0], x[1] - p[1], x[2] - p[2], out, 0)
    _rotate_into(R_BW, v_ff_W[0], v_ff_W[1], v_ff_W[2], out, 1)
    m = 0
    for k in range(used.shape[0]):
        if used[k] > 0.5:
            o = points_W[3 * k : 3 * k + 3]
            _rotate_into(R_BW, o[0] - p[0], o[1] - p[1], o[2] - p[2], out, 2 + m)
            m += 1
    return m


@functools.lru_cache(maxsize=8)
def arm_plant(height: float):
    """An arm-only MultibodyPlant of the person (base welded at the origin), built once."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModelsFromString(human_model.human_urdf(height), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(human_model.BASE_LINK, instance))
    plant.Finalize()
    return plant


@dc.dataclass
class ReachResult:
    """One generated reach (base frame)."""

    hand: np.ndarray  # (90, 3) hand positions at k / 30 s, m
    q: np.ndarray  # (90, 9) joint positions at the same instants, rad
    qdot_max: np.ndarray  # (9,) largest |joint speed| over the reach, rad/s
    x_des: np.ndarray  # (90, 3) the reference at the samples, m


class HumanArmCore:
    """The numerical core: one step of eqs. 1-3 and whole reaches, on an arm-only plant.

    Drake gives the hand's position and Jacobian; the rest of a step runs compiled (numba).

    Holds a scratch plant Context of its own (written before every use, so no information
    passes between calls): one core serves any number of callers one at a time.
    """

    def __init__(
        self,
        height: float = human_model.DEFAULT_HEIGHT,
        params: GeneratorParams | None = None,
        theta_sec=None,
    ):
        self.height = float(height)
        self.params = params or GeneratorParams()
        self.theta_sec = np.asarray(
            human_model.RELAXED_POSTURE if theta_sec is None else theta_sec, dtype=float
        )
        if self.theta_sec.shape != (N_JOINTS,):
            raise ValueError(f"theta_sec needs {N_JOINTS} joint angles, got {self.theta_sec.shape}")
        self.plant = arm_plant(self.height)
        self._context = self.plant.CreateDefaultContext()
        self._hand = self.plant.GetFrameByName(human_model.HAND_FRAME)
        self._world = self.plant.world_frame()
        self.lower = self.plant.GetPositionLowerLimits()
        self.upper = self.plant.GetPositionUpperLimits()
        self.speed_limits = self.plant.GetVelocityUpperLimits()
        self._zero = np.zeros(3)
        p = self.params
        dt = p.time_step
        rate = 1.0 / dt
        self._inv_weights = 1.0 / np.asarray(p.joint_weights, dtype=float)
        # Rows: the position limits as speeds over one step (lower, upper), the speed limits.
        self._limits = np.array([self.lower / dt, self.upper / dt, self.speed_limits])
        # The step's constants: dt, Kp + Kd / dt, Kd / dt, Ki, Krep, rho_0, lambda^2.
        gains = (dt, p.kp + p.kd * rate, p.kd * rate, p.ki, p.krep, p.influence_distance)
        self._gains = (*(float(v) for v in gains), float(p.damping) ** 2)
        self._no_obstacles = np.zeros((0, 3))
        # One step now loads (or compiles) the compiled step, so no simulated step pays for it.
        self.step(self.theta_sec, self.hand_position(self.theta_sec), self._zero, self._zero, None)

    def hand_position(self, q) -> np.ndarray:
        """Forward kinematics of the hand (base frame), m."""
        self.plant.SetPositions(self._context, q)
        return self.plant.CalcPointsPositions(
            self._context, self._hand, self._zero, self._world
        ).ravel()

    def hand_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Hand position (3,) and translational Jacobian (3, 9) at q (base frame)."""
        plant, ctx = self.plant, self._context
        plant.SetPositions(ctx, q)
        x = plant.CalcPointsPositions(ctx, self._hand, self._zero, self._world).ravel()
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, self._hand, self._zero, self._world, self._world
        )
        return x, J

    def step(
        self,
        q: np.ndarray,
        x_des: np.ndarray,
        v_ff: np.ndarray,
        integral: np.ndarray,
        e_prev: np.ndarray | None,
        obstacles: np.ndarray | None = None,
        k_null: float | None = None,
        out: np.ndarray | None = None,
    ):
        """One integration step from q. ``e_prev`` None: the first step (no derivative kick).

        Joints whose speed would break a speed limit, or carry them past a position limit
        within the step, are held at that bound and the rest of the task velocity is re-solved
        on the other joints (repeated until none is out of bounds).

        Returns (q_next, theta_dot, integral_next, e, x), x the hand at q; the first four are
        consecutive views of one array of 2 N_JOINTS + 6 (``out`` when given).
        """
        p = self.params
        x, J = self.hand_jacobian(q)
        if out is None:
            out = np.empty(2 * N_JOINTS + 6)
        _step_kernel(
            np.asarray(q, dtype=float),
            x,
            J,
            np.asarray(x_des, dtype=float),
            np.asarray(v_ff, dtype=float),
            np.asarray(integral, dtype=float),
            x if e_prev is None else np.asarray(e_prev, dtype=float),
            e_prev is not None,
            self._no_obstacles
            if obstacles is None
            else np.asarray(obstacles, dtype=float).reshape(-1, 3),
            float(p.k_null if k_null is None else k_null),
            self.theta_sec,
            self._inv_weights,
            self._limits,
            *self._gains,
            out,
        )
        # Within the bounds, q_next stays within the limits (up to rounding).
        n = N_JOINTS
        return out[:n], out[n : 2 * n], out[2 * n : 2 * n + 3], out[2 * n + 3 : 2 * n + 6], x

    def start_posture(self, start, q_seed=None) -> np.ndarray:
        """Joint angles that put the hand at ``start`` (base frame), by Drake IK (1 mm)."""
        ok, q, err = human_model.human_hand_ik(
            np.asarray(start, dtype=float), RigidTransform(), self.height, q_seed, 0.001
        )
        if not ok:
            raise ValueError(f"start {np.round(start, 3)} is out of reach ({err * 100:.1f} cm)")
        return q

    def reach(
        self,
        target=None,
        *,
        q0=None,
        start=None,
        duration: float = 0.9,
        reference_kind: str = DEFAULT_REFERENCE,
        x_des=None,
        v_ff=None,
        obstacles=None,
        k_null: float | None = None,
        shape=None,
    ) -> ReachResult:
        """One 3 s reach from ``q0`` (or from the IK posture at ``start``; default: home).

        The reference is a ``reference_kind`` ramp to ``target`` (taking ``duration`` s), or
        given arrays ``x_des`` (and optional ``v_ff``) sampled at the integration rate, shape
        (90 * substeps, 3), for tracking a person's reference offline. ``obstacles``: (M, 3)
        points. All in the base frame. ``shape``: the human-like reference's nuisances
        (:func:`reference`). Deterministic.
        """
        p = self.params
        steps = (N_SAMPLES - 1) * p.substeps
        if q0 is None:
            q0 = (
                np.asarray(human_model.HOME_POSTURE, dtype=float)
                if start is None
                else self.start_posture(start)
            )
        q = np.clip(np.asarray(q0, dtype=float), self.lower, self.upper)
        x0 = self.hand_position(q)
        times = np.arange(steps + 1) * p.time_step
        if x_des is None:
            if target is None:
                raise ValueError("give a target or x_des")
            x_des, v_ff = reference(reference_kind, x0, target, duration, times, shape)
        else:
            x_des = np.asarray(x_des, dtype=float)[: steps + 1]
            v_ff = np.zeros_like(x_des) if v_ff is None else np.asarray(v_ff, dtype=float)
            if len(x_des) < steps + 1 or len(v_ff) < steps + 1:
                raise ValueError(f"x_des and v_ff need {steps + 1} rows at {1 / p.time_step} Hz")
        obstacles = None if obstacles is None else np.atleast_2d(np.asarray(obstacles, float))
        hand = np.empty((N_SAMPLES, 3))
        qs = np.empty((N_SAMPLES, N_JOINTS))
        qdot_max = np.zeros(N_JOINTS)
        integral, e_prev = np.zeros(3), None
        for i in range(steps):
            q_next, qdot, integral, e_prev, x = self.step(
                q, x_des[i], v_ff[i], integral, e_prev, obstacles, k_null
            )
            if i % p.substeps == 0:
                hand[i // p.substeps], qs[i // p.substeps] = x, q
            np.maximum(qdot_max, np.abs(qdot), out=qdot_max)
            q = q_next
        hand[-1], qs[-1] = self.hand_position(q), q
        return ReachResult(hand, qs, qdot_max, x_des[:: p.substeps])


_STATE = {"q": slice(0, 9), "v": slice(9, 18), "integral": slice(18, 21), "e": slice(21, 24)}
_STARTED = 24
_STATE_SIZE = 25


class HumanArmGenerator(LeafSystem):
    """Drives the 9-DoF arm towards a hand reference (eqs. 1-3); outputs the PD's desired state.

    Ports (world frame; ``X_W_base`` places the person): ``hand_reference`` (3) x_des,
    ``hand_reference_velocity`` (3) v_ff (unconnected: zero), ``arm_state`` (18) [q, v] of the
    arm, read at initialization to start q_cmd there; ``obstacle_points`` (3 * max_obstacles)
    stacked points and ``obstacle_mask`` (max_obstacles) > 0.5 where a row is used (unconnected:
    no obstacles / every row used). Outputs ``desired_state`` (18) [q_cmd, v_cmd] and
    ``hand_position`` (3), the hand at q_cmd.

    State (discrete, updated every ``params.time_step`` from ``offset`` s on): q_cmd (9), v_cmd
    (9), the error's integral (3), the previous error (3), and a started flag. q_cmd is
    integrated kinematically from the commanded state, not the measured one (no PD lag in the
    loop). A diagram whose plant steps at the same rate sets ``offset`` to just under one period,
    so each command is computed just before the plant step that applies it (at offset 0 the two
    events coincide and the plant applies the command of the period before: a period's lag).
    """

    def __init__(
        self,
        height: float = human_model.DEFAULT_HEIGHT,
        params: GeneratorParams | None = None,
        theta_sec=None,
        max_obstacles: int = 4,
        X_W_base: RigidTransform | None = None,
        offset: float = 0.0,
    ):
        super().__init__()
        self._core = HumanArmCore(height, params, theta_sec)
        X = X_W_base if X_W_base is not None else RigidTransform()
        self._R_BW = np.ascontiguousarray(X.rotation().matrix().T)
        self._p_WB = X.translation().copy()
        self._max_obstacles = int(max_obstacles)
        # Unconnected optional inputs: no feed-forward, every obstacle row used / none at all.
        self._zero_velocity = np.zeros(3)
        self._all_rows = np.ones(self._max_obstacles)
        self._no_points, self._no_rows = np.zeros(3 * self._max_obstacles), np.zeros(0)
        # Loads (or compiles) the input transform now, not on the first simulated step.
        _inputs_to_base(
            self._R_BW, self._p_WB, self._p_WB, self._zero_velocity, self._no_points,
            self._all_rows, np.empty((2 + self._max_obstacles, 3)),
        )  # fmt: skip

        self._ref = self.DeclareVectorInputPort("hand_reference", 3)
        self._ref_v = self.DeclareVectorInputPort("hand_reference_velocity", 3)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * N_JOINTS)
        self._obstacles = self.DeclareVectorInputPort("obstacle_points", 3 * self._max_obstacles)
        self._obstacle_mask = self.DeclareVectorInputPort("obstacle_mask", self._max_obstacles)

        initial = np.zeros(_STATE_SIZE)
        initial[_STATE["q"]] = human_model.HOME_POSTURE
        self._state = self.DeclareDiscreteState(initial)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._core.params.time_step, offset, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "desired_state", BasicVector(2 * N_JOINTS), self._calc_desired_state, ticket
        )
        self.DeclareVectorOutputPort(
            "hand_position", BasicVector(3), self._calc_hand_position, ticket
        )

    @property
    def core(self) -> HumanArmCore:
        """The plain numerical core this system wraps."""
        return self._core

    @property
    def core_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint position limits (lower, upper), rad."""
        return self._core.lower, self._core.upper

    def _initialize(self, context, discrete_state):
        q0 = self._arm_state.Eval(context)[:N_JOINTS]
        s = np.zeros(_STATE_SIZE)
        s[_STATE["q"]] = np.clip(q0, self._core.lower, self._core.upper)
        discrete_state.set_value(self._state, s)

    def _inputs_B(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_des, v_ff and the used obstacle points (M, 3), in the base frame."""
        v_ff = self._ref_v.Eval(context) if self._ref_v.HasValue(context) else self._zero_velocity
        if not self._obstacles.HasValue(context):
            points, used = self._no_points, self._no_rows
        elif self._obstacle_mask.HasValue(context):
            points, used = self._obstacles.Eval(context), self._obstacle_mask.Eval(context)
        else:
            points, used = self._obstacles.Eval(context), self._all_rows
        rows = np.empty((2 + self._max_obstacles, 3))
        m = _inputs_to_base(
            self._R_BW, self._p_WB, self._ref.Eval(context), v_ff, points, used, rows
        )
        return rows[0], rows[1], rows[2 : 2 + m]

    def _update(self, context, discrete_state):
        # A writable copy of the state: the compiled step then sees the same array types here
        # as in offline reaches (one compilation).
        s = context.get_discrete_state(self._state).get_value().copy()
        x_des, v_ff, obstacles = self._inputs_B(context)
        e_prev = s[_STATE["e"]] if s[_STARTED] > 0.5 else None
        out = np.empty(_STATE_SIZE)  # [q_next, qdot, integral, e] from the step, then started
        self._core.step(
            s[_STATE["q"]], x_des, v_ff, s[_STATE["integral"]], e_prev, obstacles,
            out=out[:_STARTED],
        )  # fmt: skip
        out[_STARTED] = 1.0
        discrete_state.set_value(self._state, out)

    def _calc_desired_state(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[:18])

    def _calc_hand_position(self, context, output):
        q = context.get_discrete_state(self._state).get_value()[_STATE["q"]]
        p_B = self._core.hand_position(q)
        output.SetFromVector(self._R_BW.T @ p_B + self._p_WB)
