"""UR5e arm model, soft gripper model and a tool-down inverse-kinematics helper.

Models
------
``ur5e_urdf()`` generates a URDF of the Universal Robots UR5e (e-Series, *not* the CB3 UR5)
built from the official DH parameters, so that forward kinematics from ``base_link`` to
``tool0`` equals ``Rz(pi) @ dh_forward_kinematics(q)`` to machine precision.

Frames of the "ur5e" model (ROS ur_description naming):

* ``base_link``          root link; the DH base frame rotated by pi about z (ROS convention).
* ``base_link_inertia``  the DH base frame (fixed joint ``base_link-base_link_inertia``).
* ``shoulder_link`` ... ``wrist_3_link``  moved by the six revolute joints in ``UR5E_JOINTS``.
  Each link frame sits on its joint axis with z along the axis; joint i's origin is
  ``Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i)`` (standard DH regrouped; Rz and Tz commute).
* ``tool0``              the flange frame, DH frame 6 (coincides with ``wrist_3_link``).

Every joint has a ``SimpleTransmission`` with ``<drake:controller_gains>``, so on a discrete
(SAP) MultibodyPlant the arm is position controlled through
``plant.get_desired_state_input_port(ur5e_instance)`` (12-vector ``[q_d, v_d]``).  Without any
feed-forward the gains in ``UR5E_PD_GAINS`` hold the flange within 1 mm under gravity.  The
six arm links (and ``base_link_inertia``) share a collision filter group that ignores itself,
so the arm does not self-collide in simulation.

``gripper_urdf()`` generates the "soft_gripper" model (Soft Robotics mGrip-like): a single
rigid body ``gripper_base`` (8 cm hub and four soft fingers, 0.4 kg) to be welded to the UR5e
``tool0`` frame with identity pose (gripper z along tool0 z), and a ``tcp`` frame on the tool
axis ``TCP_OFFSET`` = 0.14 m from the flange, between the fingertips.

Mounting
--------
The scene mounts ``base_link`` on the table top (z = 0) at world (0.33, 0, 0) with a yaw of
``UR5E_BASE_YAW`` = pi about world z, i.e. ``default_X_W_base()`` returns
``RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.33, 0.0, 0.0])``.  With this yaw the
arm's zero configuration (shoulder_pan = 0) stretches towards world -x, facing the human.

Run ``python -m models.ur5e_model`` to (re)write ``models/urdf/ur5e.urdf`` and
``models/urdf/soft_gripper.urdf``; load them with
``parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))`` and
``parser.AddModels(url="package://hrc_models/ur5e.urdf")``.
"""

from __future__ import annotations

import functools
import math
import pathlib

import numpy as np

from models import URDF_DIR

MODELS_DIR = URDF_DIR
UR5E_URDF_PATH = MODELS_DIR / "ur5e.urdf"
GRIPPER_URDF_PATH = MODELS_DIR / "soft_gripper.urdf"
PACKAGE_XML_PATH = MODELS_DIR / "package.xml"
UR5E_URL = "package://hrc_models/ur5e.urdf"
GRIPPER_URL = "package://hrc_models/soft_gripper.urdf"

# --------------------------------------------------------------------------------------------
# Published UR5e data (Universal Robots, e-Series UR5e).
# --------------------------------------------------------------------------------------------
UR5E_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
UR5E_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
UR5E_ACTUATORS = tuple(name.replace("_joint", "_motor") for name in UR5E_JOINTS)

# Standard DH: T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
UR5E_DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
UR5E_DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
UR5E_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
UR5E_LINK_MASSES = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)  # kg, shoulder .. wrist_3
UR5E_BASE_MASS = 4.0  # kg, approximate (the base is welded to the table anyway)

UR5E_POSITION_LOWER = (
    -2 * math.pi,
    -2 * math.pi,
    -math.pi,
    -2 * math.pi,
    -2 * math.pi,
    -2 * math.pi,
)
UR5E_POSITION_UPPER = tuple(-x for x in UR5E_POSITION_LOWER)
UR5E_VELOCITY_LIMITS = (math.pi,) * 6  # rad/s (180 deg/s)
UR5E_EFFORT_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)  # N m

# Joint PD gains used by Drake's SAP solver for the desired-state input (tau = Kp e + Kd e_dot,
# clamped to the effort limits).  Kp is sized so that the worst-case gravity load (arm
# stretched horizontally, gripper attached) deflects the flange by < 1 mm; Kd is roughly
# critical for the stretched-arm inertia.
UR5E_PD_GAINS = (
    (2.0e5, 2.0e3),
    (2.0e5, 2.0e3),
    (1.0e5, 1.0e3),
    (2.0e4, 1.0e2),
    (2.0e4, 1.0e2),
    (1.0e4, 5.0e1),
)

# --------------------------------------------------------------------------------------------
# Soft gripper (Soft Robotics mGrip-like) data.
# --------------------------------------------------------------------------------------------
TCP_OFFSET = 0.14  # m, from the flange (tool0) along tool z to the grasp point
GRIPPER_MASS = 0.4  # kg
GRIPPER_HUB_RADIUS = 0.04  # m (8 cm diameter)
GRIPPER_HUB_LENGTH = 0.06  # m, hub spans z in [0, 0.06] of gripper_base
GRIPPER_FINGER_LENGTH = 0.09  # m, fingers span z in [0.06, 0.15]
GRIPPER_FINGER_RADIAL = 0.032  # m, finger centre distance from the tool axis
GRIPPER_FINGER_THICKNESS = 0.012  # m (radial); inner faces at 0.026 m from the axis
GRIPPER_FINGER_WIDTH = 0.02  # m (tangential)
GRIPPER_FINGER_MASS = 0.025  # kg each

# --------------------------------------------------------------------------------------------
# Mounting in the packing scene and home posture.
# --------------------------------------------------------------------------------------------
UR5E_BASE_XYZ_W = (0.33, 0.0, 0.0)
UR5E_BASE_YAW = math.pi  # rad about world z; shoulder_pan = 0 then points towards world -x

# Elbow up, tool pointing straight down, wrist above the robot's own base area.
HOME_POSTURE = np.array([0.0, -2.2, 1.8, -math.pi / 2 + 0.4, -math.pi / 2, 0.0])

UR_GREY = "0.75 0.75 0.76 1"
UR_DARK = "0.25 0.25 0.27 1"
UR_BLUE = "0.38 0.60 0.80 1"
GRIPPER_BLACK = "0.12 0.12 0.13 1"
FINGER_BLUE = "0.25 0.45 0.85 1"


# --------------------------------------------------------------------------------------------
# Kinematics.
# --------------------------------------------------------------------------------------------
def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_forward_kinematics(q) -> np.ndarray:
    """4x4 pose of the flange (DH frame 6 == tool0) in the DH base frame (standard DH)."""
    q = np.asarray(q, dtype=float).reshape(6)
    T = np.eye(4)
    for i in range(6):
        T = T @ _dh(q[i], UR5E_DH_D[i], UR5E_DH_A[i], UR5E_DH_ALPHA[i])
    return T


# --------------------------------------------------------------------------------------------
# URDF generation.
# --------------------------------------------------------------------------------------------
def _f(x: float) -> str:
    x = float(x)
    if abs(x) < 1e-15:
        return "0"
    return repr(x)


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _cylinder_inertia(m: float, r: float, length: float) -> tuple[float, float, float]:
    """Principal moments (Ixx, Iyy, Izz) of a solid cylinder with its axis along z."""
    i_side = m * (3.0 * r * r + length * length) / 12.0
    return i_side, i_side, 0.5 * m * r * r


def _inertial(m: float, com, inertia_diag, rpy=(0.0, 0.0, 0.0)) -> str:
    m = round(m, 12)
    com = [round(c, 12) for c in com]
    ixx, iyy, izz = (round(i, 12) for i in inertia_diag)
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_v(*com)}" rpy="{_v(*rpy)}"/>\n'
        f'      <mass value="{_f(m)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _shape(
    kind: str, geometry: str, xyz, rpy, name: str, color: str | None, extra: str = ""
) -> str:
    material = ""
    if color is not None:
        material = f'      <material name="{name}_color"><color rgba="{color}"/></material>\n'
    return (
        f'    <{kind} name="{name}">\n'
        f'      <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f"{material}{extra}"
        f"    </{kind}>\n"
    )


def _cyl(r: float, length: float) -> str:
    return f'<cylinder radius="{_f(r)}" length="{_f(length)}"/>'


def _box(sx: float, sy: float, sz: float) -> str:
    return f'<box size="{_v(sx, sy, sz)}"/>'


# Cylinder pieces of each UR5e link, in the link frame: (name, radius, length, xyz, rpy, colour).
_ALONG_X = (0.0, math.pi / 2, 0.0)
_ALONG_Z = (0.0, 0.0, 0.0)
_UR5E_PIECES = {
    "base_link_inertia": [("base", 0.075, 0.09, (0.0, 0.0, 0.045), _ALONG_Z, UR_DARK)],
    "shoulder_link": [("shoulder", 0.06, 0.15, (0.0, 0.0, 0.0), _ALONG_Z, UR_BLUE)],
    "upper_arm_link": [
        ("shoulder_lift", 0.06, 0.14, (0.0, 0.0, 0.11), _ALONG_Z, UR_BLUE),
        ("upper_arm_tube", 0.045, 0.31, (-0.2125, 0.0, 0.138), _ALONG_X, UR_GREY),
    ],
    "forearm_link": [
        ("elbow", 0.05, 0.13, (0.0, 0.0, 0.07), _ALONG_Z, UR_BLUE),
        ("forearm_tube", 0.038, 0.30, (-0.1961, 0.0, 0.007), _ALONG_X, UR_GREY),
    ],
    "wrist_1_link": [("wrist_1", 0.045, 0.17, (0.0, 0.0, -0.025), _ALONG_Z, UR_BLUE)],
    "wrist_2_link": [("wrist_2", 0.045, 0.12, (0.0, 0.0, 0.0), _ALONG_Z, UR_BLUE)],
    "wrist_3_link": [("wrist_3", 0.045, 0.05, (0.0, 0.0, -0.025), _ALONG_Z, UR_GREY)],
}

# Solid-cylinder inertia approximation of each link: (mass, radius, length, com, rpy of axis).
_UR5E_INERTIA = {
    "base_link_inertia": (UR5E_BASE_MASS, 0.075, 0.09, (0.0, 0.0, 0.045), _ALONG_Z),
    "shoulder_link": (UR5E_LINK_MASSES[0], 0.06, 0.15, (0.0, 0.0, 0.0), _ALONG_Z),
    "upper_arm_link": (UR5E_LINK_MASSES[1], 0.054, 0.425, (-0.2125, 0.0, 0.138), _ALONG_X),
    "forearm_link": (UR5E_LINK_MASSES[2], 0.04, 0.3922, (-0.1961, 0.0, 0.007), _ALONG_X),
    "wrist_1_link": (UR5E_LINK_MASSES[3], 0.045, 0.12, (0.0, 0.0, 0.0), _ALONG_Z),
    "wrist_2_link": (UR5E_LINK_MASSES[4], 0.045, 0.12, (0.0, 0.0, 0.0), _ALONG_Z),
    "wrist_3_link": (UR5E_LINK_MASSES[5], 0.045, 0.05, (0.0, 0.0, -0.0229), _ALONG_Z),
}


def _ur5e_link(name: str) -> str:
    m, r, length, com, rpy = _UR5E_INERTIA[name]
    out = f'  <link name="{name}">\n'
    out += _inertial(m, com, _cylinder_inertia(m, r, length), rpy)
    for piece, pr, pl, xyz, prpy, color in _UR5E_PIECES[name]:
        out += _shape("visual", _cyl(pr, pl), xyz, prpy, f"{piece}_visual", color)
    for piece, pr, pl, xyz, prpy, _ in _UR5E_PIECES[name]:
        out += _shape("collision", _cyl(pr, pl), xyz, prpy, f"{piece}_collision", None)
    out += "  </link>\n"
    return out


def _joint_origin(i: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Origin (xyz, rpy) of joint i (0-based) in its parent link: Tx(a) Rx(alpha) Tz(d)."""
    a = UR5E_DH_A[i - 1] if i > 0 else 0.0
    alpha = UR5E_DH_ALPHA[i - 1] if i > 0 else 0.0
    d = UR5E_DH_D[i]
    xyz = (a, -d * math.sin(alpha), d * math.cos(alpha))
    return xyz, (alpha, 0.0, 0.0)


def ur5e_urdf() -> str:
    """URDF text of the UR5e ("ur5e"), root link ``base_link``, flange frame ``tool0``."""
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by models/ur5e_model.py; do not edit by hand. -->\n",
        "<!-- UR5e (e-Series) from the official DH parameters; primitive geometry. -->\n",
        '<robot name="ur5e" xmlns:drake="http://drake.mit.edu">\n',
        '  <link name="base_link"/>\n',
        _ur5e_link("base_link_inertia"),
        '  <joint name="base_link-base_link_inertia" type="fixed">\n'
        '    <parent link="base_link"/>\n'
        '    <child link="base_link_inertia"/>\n'
        f'    <origin xyz="0 0 0" rpy="{_v(0.0, 0.0, math.pi)}"/>\n'
        "  </joint>\n",
    ]
    parents = ("base_link_inertia",) + UR5E_LINKS[:-1]
    for i, (joint, link, parent) in enumerate(zip(UR5E_JOINTS, UR5E_LINKS, parents, strict=True)):
        xyz, rpy = _joint_origin(i)
        parts.append(_ur5e_link(link))
        parts.append(
            f'  <joint name="{joint}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n'
            f'    <child link="{link}"/>\n'
            f'    <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(UR5E_POSITION_LOWER[i])}" upper="{_f(UR5E_POSITION_UPPER[i])}"'
            f' effort="{_f(UR5E_EFFORT_LIMITS[i])}" velocity="{_f(UR5E_VELOCITY_LIMITS[i])}"/>\n'
            '    <dynamics damping="0" friction="0"/>\n'
            "  </joint>\n"
        )
    parts.append(
        '  <link name="tool0"/>\n'
        '  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">\n'
        '    <parent link="wrist_3_link"/>\n'
        '    <child link="tool0"/>\n'
        f'    <origin xyz="{_v(UR5E_DH_A[5], 0.0, 0.0)}" rpy="{_v(UR5E_DH_ALPHA[5], 0.0, 0.0)}"/>\n'
        "  </joint>\n"
    )
    for joint, motor, (kp, kd) in zip(UR5E_JOINTS, UR5E_ACTUATORS, UR5E_PD_GAINS, strict=True):
        parts.append(
            f'  <transmission name="{joint.replace("_joint", "_trans")}">\n'
            "    <type>transmission_interface/SimpleTransmission</type>\n"
            f'    <joint name="{joint}">\n'
            "      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>\n"
            "    </joint>\n"
            f'    <actuator name="{motor}">\n'
            f'      <drake:controller_gains p="{_f(kp)}" d="{_f(kd)}"/>\n'
            "    </actuator>\n"
            "  </transmission>\n"
        )
    members = "".join(
        f'    <drake:member link="{link}"/>\n' for link in ("base_link_inertia",) + UR5E_LINKS
    )
    parts.append(
        '  <drake:collision_filter_group name="ur5e_arm">\n'
        f"{members}"
        '    <drake:ignored_collision_filter_group name="ur5e_arm"/>\n'
        "  </drake:collision_filter_group>\n"
    )
    parts.append("</robot>\n")
    return "".join(parts)


def _gripper_pieces() -> list[tuple[str, str, tuple, tuple, str, float, np.ndarray]]:
    """(name, geometry, xyz, rpy, colour, mass, inertia about own centre in gripper_base axes)."""
    hub_mass = GRIPPER_MASS - 4 * GRIPPER_FINGER_MASS
    h = GRIPPER_HUB_LENGTH
    pieces = [
        (
            "hub",
            _cyl(GRIPPER_HUB_RADIUS, h),
            (0.0, 0.0, h / 2),
            (0.0, 0.0, 0.0),
            GRIPPER_BLACK,
            hub_mass,
            np.diag(_cylinder_inertia(hub_mass, GRIPPER_HUB_RADIUS, h)),
        )
    ]
    fl, ft, fw, fm = (
        GRIPPER_FINGER_LENGTH,
        GRIPPER_FINGER_THICKNESS,
        GRIPPER_FINGER_WIDTH,
        GRIPPER_FINGER_MASS,
    )
    zc = h + fl / 2
    for k in range(4):
        yaw = k * math.pi / 2
        c, s = math.cos(yaw), math.sin(yaw)
        # Box axes: x radial (thickness), y tangential (width), z along the tool axis.
        box_inertia = np.diag(
            [fm * (fw**2 + fl**2) / 12, fm * (ft**2 + fl**2) / 12, fm * (ft**2 + fw**2) / 12]
        )
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pieces.append(
            (
                f"finger_{k}",
                _box(ft, fw, fl),
                (GRIPPER_FINGER_RADIAL * c, GRIPPER_FINGER_RADIAL * s, zc),
                (0.0, 0.0, yaw),
                FINGER_BLUE,
                fm,
                R @ box_inertia @ R.T,
            )
        )
    return pieces


def gripper_urdf() -> str:
    """URDF text of the soft gripper ("soft_gripper"), root ``gripper_base``, frame ``tcp``."""
    pieces = _gripper_pieces()
    m_total = sum(p[5] for p in pieces)
    com = sum(p[5] * np.array(p[2]) for p in pieces) / m_total
    inertia = np.zeros((3, 3))
    for _, _, xyz, _, _, m, i_own in pieces:
        r = np.array(xyz) - com
        inertia += i_own + m * (r @ r * np.eye(3) - np.outer(r, r))
    # The four-fold symmetric layout makes the composite inertia diagonal.
    inertia = np.round(inertia, 12)
    inertia[np.abs(inertia) < 1e-15] = 0.0
    com = np.round(com, 12)
    m_total = round(m_total, 12)
    out = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by models/ur5e_model.py; do not edit by hand. -->\n",
        "<!-- Soft Robotics mGrip-like 4-finger soft gripper; weld gripper_base to ur5e tool0. -->\n",
        '<robot name="soft_gripper" xmlns:drake="http://drake.mit.edu">\n',
        '  <link name="gripper_base">\n',
        "    <inertial>\n"
        f'      <origin xyz="{_v(*com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(m_total)}"/>\n'
        f'      <inertia ixx="{_f(inertia[0, 0])}" ixy="{_f(inertia[0, 1])}"'
        f' ixz="{_f(inertia[0, 2])}" iyy="{_f(inertia[1, 1])}" iyz="{_f(inertia[1, 2])}"'
        f' izz="{_f(inertia[2, 2])}"/>\n'
        "    </inertial>\n",
    ]
    for name, geometry, xyz, rpy, color, _, _ in pieces:
        out.append(_shape("visual", geometry, xyz, rpy, f"{name}_visual", color))
    friction = (
        "      <drake:proximity_properties>\n"
        '        <drake:mu_dynamic value="1.0"/>\n'
        '        <drake:mu_static value="1.0"/>\n'
        "      </drake:proximity_properties>\n"
    )
    for name, geometry, xyz, rpy, _, _, _ in pieces:
        extra = friction if name.startswith("finger") else ""
        out.append(_shape("collision", geometry, xyz, rpy, f"{name}_collision", None, extra))
    out.append("  </link>\n")
    out.append(
        f'  <frame name="tcp" link="gripper_base" xyz="0 0 {_f(TCP_OFFSET)}" rpy="0 0 0"/>\n'
    )
    out.append("</robot>\n")
    return "".join(out)


def write_urdfs() -> tuple[pathlib.Path, pathlib.Path]:
    """Write ``models/urdf/ur5e.urdf`` and ``models/urdf/soft_gripper.urdf``."""
    MODELS_DIR.mkdir(parents=True, exist_ok=True)
    UR5E_URDF_PATH.write_text(ur5e_urdf())
    GRIPPER_URDF_PATH.write_text(gripper_urdf())
    return UR5E_URDF_PATH, GRIPPER_URDF_PATH


# --------------------------------------------------------------------------------------------
# Plant helpers.
# --------------------------------------------------------------------------------------------
def default_X_W_base():
    """Pose of ``base_link`` in the packing scene: RigidTransform(Rz(pi), [0.33, 0, 0])."""
    from pydrake.math import RigidTransform, RotationMatrix

    return RigidTransform(RotationMatrix.MakeZRotation(UR5E_BASE_YAW), list(UR5E_BASE_XYZ_W))


def add_ur5e_with_gripper(plant, X_W_base=None, parser=None):
    """Add the UR5e welded at ``X_W_base`` (default ``default_X_W_base()``) and the gripper
    welded at tool0; returns ``(ur5e_instance, gripper_instance)``.  Loads the committed URDFs
    through the ``hrc_models`` package."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser

    if X_W_base is None:
        X_W_base = default_X_W_base()
    if parser is None:
        parser = Parser(plant)
    if not parser.package_map().Contains("hrc_models"):
        parser.package_map().AddPackageXml(str(PACKAGE_XML_PATH))
    (arm,) = parser.AddModels(url=UR5E_URL)
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", arm), X_W_base)
    plant.WeldFrames(
        plant.GetFrameByName("tool0", arm),
        plant.GetFrameByName("gripper_base", gripper),
        RigidTransform(),
    )
    return arm, gripper


def _pose_key(X_W_base) -> tuple[float, ...]:
    return tuple(float(x) for x in X_W_base.GetAsMatrix34().ravel())


@functools.lru_cache(maxsize=8)
def _ik_plant(key: tuple[float, ...]):
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant

    X_W_base = RigidTransform(np.array(key).reshape(3, 4))
    plant = MultibodyPlant(0.0)
    arm, gripper = add_ur5e_with_gripper(plant, X_W_base)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    tcp = plant.GetFrameByName("tcp", gripper)
    return plant, context, tcp


_POSITION_COST = 1.0e4  # weight on squared tcp / tool-axis point errors (1/m^2)
_AXIS_POINT = 0.1  # m, second point on the tool axis used to keep the tool vertical
_HOME_COST = 1.0e-2  # weight on squared joint distance from HOME_POSTURE (1/rad^2)
_IK_SEEDS = (
    np.array([0.0, -1.2, 1.6, -1.97, -math.pi / 2, 0.0]),
    np.array([-0.8, -0.9, 1.4, -2.07, -math.pi / 2, 0.0]),
    np.array([0.8, -0.9, 1.4, -2.07, -math.pi / 2, 0.0]),
)


def ur5e_tool_down_ik(
    target_xyz_W,
    X_W_base,
    q_seed=None,
    tolerance: float = 0.002,
    max_tilt: float = 0.02,
) -> tuple[bool, np.ndarray, float]:
    """Joint angles putting the gripper ``tcp`` at ``target_xyz_W`` with the tool pointing down.

    Constraints: tcp position within ``tolerance`` (m, Euclidean), angle between tcp z and
    world -z at most ``max_tilt`` (rad), joint limits; yaw about the tool axis is free.  A small
    quadratic cost pulls towards ``HOME_POSTURE``.  Tries ``q_seed`` (if given), then
    ``HOME_POSTURE`` and a second elbow-up seed.  Returns ``(success, q, position_error)``;
    on failure ``q`` is the least-bad candidate found.
    """
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant, context, tcp = _ik_plant(_pose_key(X_W_base))
    world = plant.world_frame()
    target = np.asarray(target_xyz_W, dtype=float).reshape(3)
    box = tolerance / math.sqrt(3.0)

    seeds = []
    if q_seed is not None:
        seeds.append(np.asarray(q_seed, dtype=float).reshape(6))
    seeds.append(HOME_POSTURE.copy())
    seeds.extend(seed.copy() for seed in _IK_SEEDS)

    best = (False, HOME_POSTURE.copy(), math.inf)
    for seed in seeds:
        ik = InverseKinematics(plant, context, with_joint_limits=True)
        q_var = ik.q()
        ik.AddPositionConstraint(tcp, np.zeros(3), world, target - box, target + box)
        ik.AddAngleBetweenVectorsConstraint(
            world, np.array([0.0, 0.0, -1.0]), tcp, np.array([0.0, 0.0, 1.0]), 0.0, max_tilt
        )
        # Costs that pull the tcp onto the target and the tool axis onto the vertical through it
        # (a second point on the tool axis, _AXIS_POINT below the tcp), so solutions lie well
        # inside the tolerances rather than on their boundary; yaw about the axis stays free.
        ik.AddPositionCost(world, target, tcp, np.zeros(3), _POSITION_COST * np.eye(3))
        ik.AddPositionCost(
            world,
            target - np.array([0.0, 0.0, _AXIS_POINT]),
            tcp,
            np.array([0.0, 0.0, _AXIS_POINT]),
            _POSITION_COST * np.eye(3),
        )
        ik.prog().AddQuadraticErrorCost(_HOME_COST * np.eye(6), HOME_POSTURE, q_var)
        ik.prog().SetInitialGuess(q_var, seed)
        result = Solve(ik.prog())
        q = result.GetSolution(q_var)
        plant.SetPositions(context, q)
        X = tcp.CalcPoseInWorld(context)
        err = float(np.linalg.norm(X.translation() - target))
        tilt = math.acos(float(np.clip(-X.rotation().matrix()[2, 2], -1.0, 1.0)))
        ok = (
            result.is_success()
            and err <= tolerance + 1e-9
            and tilt <= max_tilt + 1e-6
            and np.all(q >= np.array(UR5E_POSITION_LOWER) - 1e-9)
            and np.all(q <= np.array(UR5E_POSITION_UPPER) + 1e-9)
        )
        if ok:
            return True, q, err
        if err < best[2]:
            best = (False, q, err)
    return best


if __name__ == "__main__":
    for path in write_urdfs():
        print(f"wrote {path}")
