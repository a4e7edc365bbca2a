"""Parametric human model: a 9-DoF torso + one arm (the left, or its mirror image), scaled by body height.

Everything is derived from one number, the standing height H (metres):

* segment lengths from the Drillis & Contini fractions of H (see :func:`segment_lengths`);
* body mass from a constant BMI (:data:`BMI`, kg/m^2), split over the segments with Winter's
  segment-mass fractions; inertias are those of the primitive shapes used for the geometry;
* PD gains that scale with the gravity load (p ~ M L ~ H^3) and stay critically damped
  (d ~ sqrt(p I) ~ H^3.5).

Frames (all in the model instance ``human``):

* ``human_base``: the root link, on the floor midway between the feet; x forward (the direction
  the person faces), y to the person's left, z up. The caller welds it to the world.
* ``trunk``: origin at the hip pivot (torso pan and tilt), axes as the base when upright.
* ``head``: origin on the trunk axis at eye height. ``gaze_origin``: between the eyes, a few cm
  forward of the trunk axis, x pointing forward (the gaze direction at zero posture).
* ``hand``: the grasp point, half the hand length beyond the wrist along the hand axis; at zero
  posture its axes are the base's (x toward the thumb, the palm faces -y, the fingers point -z).

Zero posture: trunk upright, left arm hanging straight down, palm facing the body, thumb
forward. Joint sign conventions are documented on :data:`HUMAN_JOINTS`.

``hand="right"`` builds the mirror image across the sagittal (x-z) plane: joint origins with
y negated and every joint axis ``a`` replaced by ``(-a_x, a_y, -a_z)`` (an axis is a
pseudovector: under a reflection it turns as ``det(M) M a``), so the same joint angles give the
mirror image of the left-handed posture, and limits, gains and postures are shared.

``python -m models.human_model`` writes ``models/urdf/human.urdf`` for the default height.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from models import URDF_DIR

URDF_PATH = URDF_DIR / "human.urdf"
PACKAGE_XML = URDF_DIR / "package.xml"
PACKAGE_URL = "package://hrc_models/human.urdf"

MODEL_NAME = "human"
BASE_LINK = "human_base"
HAND_FRAME = "hand"
GAZE_FRAME = "gaze_origin"
HANDS = ("left", "right")  # the reaching arm; the right is the left's mirror image

DEFAULT_HEIGHT = 1.69  # m: mean of the NCHS 2011-2014 men's and women's mean heights
BMI = 24.0  # kg/m^2, held constant when the height is scaled
GRAVITY = 9.81

#: The 9 joints in kinematic order. Signs (zero posture: arm hanging, palm toward the body):
#: torso_pan about +z (positive turns the trunk to the left); torso_tilt about +y (positive
#: leans forward); shoulder_flexion about -y (positive raises the arm forward);
#: shoulder_abduction about +x (positive raises it out to the left); shoulder_rotation about
#: the upper-arm long axis pointing to the elbow (positive = internal rotation);
#: elbow_flexion about -y (positive brings the forearm forward/up); forearm_pronation about the
#: forearm long axis pointing to the wrist (positive = pronation, palm turns backward/down);
#: wrist_flexion about -x (positive = palm-ward flexion); wrist_deviation about -y (positive =
#: radial deviation, toward the thumb).
HUMAN_JOINTS = (
    "torso_pan",
    "torso_tilt",
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
    "elbow_flexion",
    "forearm_pronation",
    "wrist_flexion",
    "wrist_deviation",
)

#: Joint position limits (rad): torso from the paper's generator, arm from the AAOS ranges.
JOINT_LIMITS = {
    "torso_pan": (-0.32, 0.32),
    "torso_tilt": (-0.12, 0.32),
    "shoulder_flexion": (-1.047, 3.14),  # extension 60 deg, flexion 180 deg
    "shoulder_abduction": (-0.52, 3.14),  # adduction ~30 deg, abduction 180 deg
    "shoulder_rotation": (-1.57, 1.57),
    "elbow_flexion": (0.0, 2.618),  # flexion 150 deg
    "forearm_pronation": (-1.396, 1.396),  # supination / pronation 80 deg
    "wrist_flexion": (-1.222, 1.396),  # extension 70 deg, flexion 80 deg
    "wrist_deviation": (-0.524, 0.349),  # ulnar 30 deg, radial 20 deg
}

#: Joint speed limits (rad/s).
VELOCITY_LIMITS = {name: (1.57 if name.startswith("torso") else 2.5) for name in HUMAN_JOINTS}

#: Effort limits (N m) at the default height (scaled with H^3, like the gravity load).
_EFFORT_LIMITS = {
    "torso_pan": 150.0,
    "torso_tilt": 300.0,
    "shoulder_flexion": 80.0,
    "shoulder_abduction": 80.0,
    "shoulder_rotation": 40.0,
    "elbow_flexion": 60.0,
    "forearm_pronation": 15.0,
    "wrist_flexion": 15.0,
    "wrist_deviation": 15.0,
}

#: PD gains (p in N m/rad, d in N m s/rad) at the default height. p is sized so that the
#: gravity load at the worst reach posture deflects the hand by only a few mm (without gravity
#: compensation); d ~ 2 sqrt(p I) with I the joint's diagonal mass-matrix entry over the working
#: postures (critical damping). Scaled with height as p ~ H^3, d ~ H^3.5.
_PD_GAINS = {
    "torso_pan": (3000.0, 150.0),
    "torso_tilt": (20000.0, 720.0),
    "shoulder_flexion": (5000.0, 96.0),
    "shoulder_abduction": (5000.0, 96.0),
    "shoulder_rotation": (800.0, 15.0),
    "elbow_flexion": (1500.0, 21.0),
    "forearm_pronation": (100.0, 1.2),
    "wrist_flexion": (120.0, 1.5),
    "wrist_deviation": (120.0, 1.5),
}

#: Winter (2009) segment masses as fractions of body mass.
MASS_FRACTIONS = {
    "head_neck": 0.081,
    "thorax_abdomen": 0.355,
    "pelvis": 0.142,
    "upper_arm": 0.028,
    "forearm": 0.016,
    "hand": 0.006,
    "thigh": 0.100,
    "leg": 0.0465,
    "foot": 0.0145,
}

#: Home posture (rad, order of HUMAN_JOINTS): standing relaxed, trunk upright, the left hand
#: resting just off the table's near edge beside the body, palm down; the hand frame is at
#: about (0.130, 0.260, 0.960) m in the base frame for the default height (world
#: (-0.47, 0.26, 0.06) for the default placement), clear of the trunk box (front at base
#: x = 0.101, |y| <= 0.144) and outside the cube region (near edge at world x = -0.36), so the
#: robot working the region keeps at least 10 cm from the resting hand. Found by
#: :func:`human_hand_ik` for that point from :data:`RELAXED_POSTURE` (the hand over the table at
#: base (0.250, 0.201, 1.026)).
HOME_POSTURE = (0.045, -0.016, -0.529, 0.159, 0.042, 1.627, 1.27, 0.008, -0.026)

#: The arm's bodies: upper arm, forearm and hand (the palm link holds the hand's geometry).
ARM_BODIES = ("upper_arm", "forearm", "palm")

#: Resting posture (rad, order of HUMAN_JOINTS) of a person not taking part: trunk upright, the
#: left arm hanging at the side, slightly out from the hip, elbow a little bent; the hand frame
#: at about (0.03, 0.28, 0.74) m in the base frame for the default height, below the table top
#: (0.90 m) and behind its near edge (0.15 m in front of the base), so nothing on the table is
#: within reach of the robot's tool near it.
REST_POSTURE = (0.0, 0.0, 0.0, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0)

#: Secondary-task posture for the generator's nullspace pull and the IK's posture cost: the hand
#: in front of the left hip, about 0.12 m above the table (the posture the surrogate's data were
#: generated with, so it stays fixed whatever the home).
RELAXED_POSTURE = (0.0, 0.0, -0.26, 0.08, 0.12, 1.68, 1.27, 0.0, 0.0)

_SKIN = "0.87 0.70 0.58 1"
_SHIRT = "0.22 0.36 0.62 1"
_TROUSERS = "0.22 0.22 0.28 1"


def body_mass(height: float) -> float:
    """Body mass (kg) of a person of the given height at the constant :data:`BMI`."""
    return BMI * height * height


def segment_lengths(height: float) -> dict[str, float]:
    """Segment lengths and landmark heights (m) from the Drillis & Contini fractions of H."""
    h = float(height)
    if not h > 0.0:
        raise ValueError(f"height must be positive, got {height}")
    return {
        "upper_arm": 0.186 * h,
        "forearm": 0.146 * h,
        "hand": 0.108 * h,
        "shoulder_width": 0.259 * h,
        "shoulder_height": 0.818 * h,
        "eye_height": 0.936 * h,
        "hip_height": 0.530 * h,
    }


def pd_gains(height: float = DEFAULT_HEIGHT) -> dict[str, tuple[float, float]]:
    """The (p, d) gains written into the URDF for each joint at this height."""
    s = height / DEFAULT_HEIGHT
    return {n: (_round(p * s**3), _round(d * s**3.5)) for n, (p, d) in _PD_GAINS.items()}


# --------------------------------------------------------------------------- URDF text


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def _f(x: float) -> str:
    """Stable, compact number formatting for the URDF text."""
    v = round(float(x), 6)
    if v == 0.0:
        v = 0.0  # no "-0"
    return f"{v:.6g}"


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


def _cylinder_inertia(m: float, r: float, length: float) -> tuple[float, float, float]:
    """Solid cylinder along z, about its centre."""
    i = m * (3 * r**2 + length**2) / 12
    return (i, i, m * r**2 / 2)


def _sphere_inertia(m: float, r: float) -> tuple[float, float, float]:
    i = 0.4 * m * r**2
    return (i, i, i)


def _inertial(m: float, com: tuple[float, float, float], inertia) -> str:
    ixx, iyy, izz = inertia
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_v(*com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(m)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _geometry_xml(shape: str, dims: tuple[float, ...]) -> str:
    if shape == "box":
        return f'<box size="{_v(*dims)}"/>'
    if shape == "cylinder":
        return f'<cylinder radius="{_f(dims[0])}" length="{_f(dims[1])}"/>'
    if shape == "capsule":
        return f'<drake:capsule radius="{_f(dims[0])}" length="{_f(dims[1])}"/>'
    if shape == "sphere":
        return f'<sphere radius="{_f(dims[0])}"/>'
    raise ValueError(shape)


def _shape(
    name: str,
    shape: str,
    dims: tuple[float, ...],
    xyz: tuple[float, float, float],
    material: str,
    collision: bool = True,
) -> str:
    geometry = _geometry_xml(shape, dims)
    out = (
        f'    <visual name="{name}">\n'
        f'      <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n'
        "    </visual>\n"
    )
    if collision:
        out += (
            f'    <collision name="{name}">\n'
            f'      <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
            f"      <geometry>{geometry}</geometry>\n"
            "    </collision>\n"
        )
    return out


def _link(name: str, body: str) -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _fixed_joint(name: str, parent: str, child: str, xyz) -> str:
    return (
        f'  <joint name="{name}" type="fixed">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
        "  </joint>\n"
    )


def _revolute_joint(name: str, parent: str, child: str, xyz, axis, effort: float) -> str:
    lo, hi = JOINT_LIMITS[name]
    return (
        f'  <joint name="{name}" type="revolute">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
        f'    <axis xyz="{_v(*axis)}"/>\n'
        f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}"'
        f' velocity="{_f(VELOCITY_LIMITS[name])}"/>\n'
        "  </joint>\n"
    )


def _transmission(name: str, p: float, d: float) -> str:
    return (
        f'  <transmission name="{name}_transmission">\n'
        "    <type>transmission_interface/SimpleTransmission</type>\n"
        f'    <joint name="{name}">\n'
        "      <hardwareInterface>EffortJointInterface</hardwareInterface>\n"
        "    </joint>\n"
        f'    <actuator name="{name}_actuator">\n'
        "      <mechanicalReduction>1</mechanicalReduction>\n"
        f'      <drake:controller_gains p="{_f(p)}" d="{_f(d)}"/>\n'
        "    </actuator>\n"
        "  </transmission>\n"
    )


def _mirrored_axis(axis, hand: str) -> tuple[float, float, float]:
    """A joint axis of the left-handed model, or its mirror image for ``hand="right"``."""
    ax, ay, az = axis
    return (-ax, ay, -az) if hand == "right" else (ax, ay, az)


def human_urdf(height: float = DEFAULT_HEIGHT, hand: str = "left") -> str:
    """URDF text of the human (model name ``human``) scaled to ``height`` metres, reaching with
    its ``hand`` (left, or right: the mirror image)."""
    if hand not in HANDS:
        raise ValueError(f"hand must be one of {HANDS}, got {hand!r}")
    h = float(height)
    seg = segment_lengths(h)
    s = h / DEFAULT_HEIGHT
    mass = body_mass(h)
    m = {k: f * mass for k, f in MASS_FRACTIONS.items()}

    l_ua, l_fa, l_h = seg["upper_arm"], seg["forearm"], seg["hand"]
    hip = seg["hip_height"]
    z_sh = seg["shoulder_height"] - hip  # shoulder above the hip pivot
    z_eye = seg["eye_height"] - hip  # eyes above the hip pivot
    y_sh = seg["shoulder_width"] / 2 * (-1.0 if hand == "right" else 1.0)

    # Primitive-shape dimensions (fractions of H chosen to look like an average adult).
    r_ua, r_fa = 0.026 * h, 0.021 * h
    hand_box = (0.050 * h, 0.018 * h, l_h)  # breadth (thumb axis), thickness, length
    r_head = 0.056 * h
    x_gaze = 0.040 * h
    trunk_w = 0.170 * h  # chest breadth: leaves a gap to the hanging arm
    trunk_d = 0.120 * h
    trunk_z0 = 0.030 * h
    trunk_h = z_sh - trunk_z0
    pelvis_box = (0.110 * h, 0.190 * h, 0.090 * h)
    r_neck = 0.030 * h
    neck_z0, neck_z1 = z_sh - 0.01 * h, z_eye - 0.6 * r_head
    leg_r, leg_y = 0.040 * h, 0.055 * h
    foot_box = (0.150 * h, 0.060 * h, 0.040 * h)
    joint_mass = 0.02 * s**3  # tiny bodies between coincident joint axes
    joint_inertia = (2e-5 * s**5,) * 3

    gains = pd_gains(h)
    efforts = {n: e * s**3 for n, e in _EFFORT_LIMITS.items()}

    parts = [
        '<?xml version="1.0"?>\n',
        f"<!-- Generated by models/human_model.py for a height of {_f(h)} m"
        f" (body mass {_f(mass)} kg at BMI {_f(BMI)}). Do not edit by hand. -->\n",
        f'<robot name="{MODEL_NAME}" xmlns:drake="http://drake.mit.edu">\n',
        f'  <material name="skin"><color rgba="{_SKIN}"/></material>\n',
        f'  <material name="shirt"><color rgba="{_SHIRT}"/></material>\n',
        f'  <material name="trousers"><color rgba="{_TROUSERS}"/></material>\n',
    ]

    # Base: legs and feet (visual only; the base is welded to the world).
    legs_mass = 2 * (m["thigh"] + m["leg"] + m["foot"])
    base = _inertial(legs_mass, (0, 0, hip / 2), _box_inertia(legs_mass, 0.15 * h, 0.2 * h, hip))
    for side, y in (("left", leg_y), ("right", -leg_y)):
        base += _shape(
            f"{side}_leg",
            "cylinder",
            (leg_r, hip - foot_box[2]),
            (0, y, foot_box[2] + (hip - foot_box[2]) / 2),
            "trousers",
            collision=False,
        )
        base += _shape(
            f"{side}_foot",
            "box",
            foot_box,
            (0.04 * h, y, foot_box[2] / 2),
            "trousers",
            collision=False,
        )
    parts.append(_link(BASE_LINK, base))

    # Pelvis: turns with torso_pan only (its centre is at the hip pivot).
    pelvis = _inertial(m["pelvis"], (0, 0, 0), _box_inertia(m["pelvis"], *pelvis_box))
    pelvis += _shape("pelvis", "box", pelvis_box, (0, 0, 0), "trousers")
    parts.append(_link("pelvis", pelvis))

    # Trunk: thorax + abdomen, with the unmodelled other arm lumped in.
    m_trunk = m["thorax_abdomen"] + m["upper_arm"] + m["forearm"] + m["hand"]
    trunk_c = (0, 0, trunk_z0 + trunk_h / 2)
    trunk = _inertial(m_trunk, trunk_c, _box_inertia(m_trunk, trunk_d, trunk_w, trunk_h))
    trunk += _shape("chest", "box", (trunk_d, trunk_w, trunk_h), trunk_c, "shirt")
    trunk += _shape(
        "neck",
        "cylinder",
        (r_neck, neck_z1 - neck_z0),
        (0, 0, (neck_z0 + neck_z1) / 2),
        "skin",
    )
    parts.append(_link("trunk", trunk))

    head = _inertial(m["head_neck"], (0, 0, 0), _sphere_inertia(m["head_neck"], r_head))
    head += _shape("head", "sphere", (r_head,), (0, 0, 0), "skin")
    parts.append(_link("head", head))

    small = _inertial(joint_mass, (0, 0, 0), joint_inertia)
    for name in ("shoulder_link_1", "shoulder_link_2", "elbow_link", "wrist_link"):
        parts.append(_link(name, small))

    ua_c = (0, 0, -l_ua / 2)
    upper_arm = _inertial(m["upper_arm"], ua_c, _cylinder_inertia(m["upper_arm"], r_ua, l_ua))
    upper_arm += _shape("upper_arm", "capsule", (r_ua, l_ua), ua_c, "skin")
    parts.append(_link("upper_arm", upper_arm))

    fa_c = (0, 0, -l_fa / 2)
    forearm = _inertial(m["forearm"], fa_c, _cylinder_inertia(m["forearm"], r_fa, l_fa))
    forearm += _shape("forearm", "capsule", (r_fa, l_fa), fa_c, "skin")
    parts.append(_link("forearm", forearm))

    hand_c = (0, 0, -l_h / 2)
    palm = _inertial(m["hand"], hand_c, _box_inertia(m["hand"], *hand_box))
    palm += _shape("hand", "box", hand_box, hand_c, "skin")
    parts.append(_link("palm", palm))

    # Joints.
    e = efforts

    def _revolute(name, parent, child, xyz, axis, effort):
        return _revolute_joint(name, parent, child, xyz, _mirrored_axis(axis, hand), effort)

    parts += [
        _revolute("torso_pan", BASE_LINK, "pelvis", (0, 0, hip), (0, 0, 1), e["torso_pan"]),
        _revolute("torso_tilt", "pelvis", "trunk", (0, 0, 0), (0, 1, 0), e["torso_tilt"]),
        _fixed_joint("neck", "trunk", "head", (0, 0, z_eye)),
        _revolute(
            "shoulder_flexion",
            "trunk",
            "shoulder_link_1",
            (0, y_sh, z_sh),
            (0, -1, 0),
            e["shoulder_flexion"],
        ),
        _revolute(
            "shoulder_abduction",
            "shoulder_link_1",
            "shoulder_link_2",
            (0, 0, 0),
            (1, 0, 0),
            e["shoulder_abduction"],
        ),
        _revolute(
            "shoulder_rotation",
            "shoulder_link_2",
            "upper_arm",
            (0, 0, 0),
            (0, 0, -1),
            e["shoulder_rotation"],
        ),
        _revolute(
            "elbow_flexion",
            "upper_arm",
            "elbow_link",
            (0, 0, -l_ua),
            (0, -1, 0),
            e["elbow_flexion"],
        ),
        _revolute(
            "forearm_pronation",
            "elbow_link",
            "forearm",
            (0, 0, 0),
            (0, 0, -1),
            e["forearm_pronation"],
        ),
        _revolute(
            "wrist_flexion",
            "forearm",
            "wrist_link",
            (0, 0, -l_fa),
            (-1, 0, 0),
            e["wrist_flexion"],
        ),
        _revolute(
            "wrist_deviation",
            "wrist_link",
            "palm",
            (0, 0, 0),
            (0, -1, 0),
            e["wrist_deviation"],
        ),
    ]
    parts += [_transmission(n, *gains[n]) for n in HUMAN_JOINTS]

    parts += [
        f'  <frame name="{HAND_FRAME}" link="palm" xyz="{_v(0, 0, -l_h / 2)}" rpy="0 0 0"/>\n',
        f'  <frame name="{GAZE_FRAME}" link="head" xyz="{_v(x_gaze, 0, 0)}" rpy="0 0 0"/>\n',
        # The person's own links never collide with each other (the motion model keeps the
        # hand off the body); they do collide with the scene.
        '  <drake:collision_filter_group name="human_self">\n',
        *(
            f'    <drake:member link="{n}"/>\n'
            for n in (
                BASE_LINK,
                "pelvis",
                "trunk",
                "head",
                "shoulder_link_1",
                "shoulder_link_2",
                "upper_arm",
                "elbow_link",
                "forearm",
                "wrist_link",
                "palm",
            )
        ),
        '    <drake:ignored_collision_filter_group name="human_self"/>\n',
        "  </drake:collision_filter_group>\n",
        "</robot>\n",
    ]
    return "".join(parts)


# --------------------------------------------------------------------------- IK


#: Weights of the quadratic cost toward RELAXED_POSTURE in the IK: small, and larger on the torso
#: so that reaches are made with the arm first (as people do) and the trunk only helps.
_POSTURE_WEIGHTS = np.diag([0.05, 0.05, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01])


@functools.lru_cache(maxsize=8)
def _arm_plant(height: float, hand: str = "left"):
    """An arm-only MultibodyPlant (continuous, no SceneGraph) with the base at the world origin."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    (instance,) = parser.AddModelsFromString(human_urdf(height, hand), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_LINK, instance))
    plant.Finalize()
    lower = plant.GetPositionLowerLimits()
    upper = plant.GetPositionUpperLimits()
    return plant, instance, lower, upper


def _hand_position(plant, context, q) -> np.ndarray:
    plant.SetPositions(context, q)
    return plant.GetFrameByName(HAND_FRAME).CalcPoseInWorld(context).translation()


def hand_position(q, height: float = DEFAULT_HEIGHT, hand: str = "left") -> np.ndarray:
    """Hand-frame position (m) in the base frame for joint angles ``q`` (HUMAN_JOINTS order)."""
    plant, _, _, _ = _arm_plant(float(height), hand)
    context = plant.CreateDefaultContext()
    return np.array(_hand_position(plant, context, np.asarray(q, dtype=float)))


def human_hand_ik(
    target_xyz_W,
    X_W_base,
    height: float = DEFAULT_HEIGHT,
    q_seed=None,
    tolerance: float = 0.005,
    hand: str = "left",
) -> tuple[bool, np.ndarray, float]:
    """Joint angles that put the ``hand`` frame within ``tolerance`` (m) of a world point.

    ``X_W_base`` (a RigidTransform) is the pose of ``human_base`` in the world. Solved with
    Drake's InverseKinematics on a cached arm-only plant (built once per height): a position
    constraint (box of half-width tolerance/sqrt(3), so the Euclidean error is within
    ``tolerance``), the model's joint limits, a position cost toward the target and a small
    quadratic cost toward RELAXED_POSTURE (heavier on the torso); tries ``q_seed`` (if given),
    HOME_POSTURE, RELAXED_POSTURE and a
    forward-reach seed. Returns (success, q, hand position error in m); on failure q is the
    best (least-error) solution found, clipped to the joint limits.
    """
    from pydrake.math import RigidTransform
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant, _, lower, upper = _arm_plant(float(height), hand)
    X_W_base = X_W_base if X_W_base is not None else RigidTransform()
    p_base = X_W_base.inverse().multiply(np.asarray(target_xyz_W, dtype=float).reshape(3))
    q_home = np.asarray(HOME_POSTURE, dtype=float)
    q_relaxed = np.asarray(RELAXED_POSTURE, dtype=float)
    hand = plant.GetFrameByName(HAND_FRAME)
    world = plant.world_frame()
    box = np.full(3, tolerance / math.sqrt(3.0))

    seeds = []
    if q_seed is not None:
        seeds.append(np.asarray(q_seed, dtype=float))
    seeds.append(q_home)
    seeds.append(q_relaxed)
    seeds.append(np.array([0.0, 0.1, 0.9, 0.1, 0.1, 0.8, 1.0, 0.0, 0.0]))

    eval_context = plant.CreateDefaultContext()
    best = (False, np.clip(seeds[0], lower, upper), math.inf)
    for seed in seeds:
        ik = InverseKinematics(plant, with_joint_limits=True)
        q = ik.q()
        ik.AddPositionConstraint(hand, np.zeros(3), world, p_base - box, p_base + box)
        ik.AddPositionCost(world, p_base, hand, np.zeros(3), 100.0 * np.eye(3))
        ik.get_mutable_prog().AddQuadraticErrorCost(_POSTURE_WEIGHTS, q_relaxed, q)
        result = Solve(ik.prog(), np.clip(seed, lower, upper))
        q_sol = np.clip(result.GetSolution(q), lower, upper)
        err = float(np.linalg.norm(_hand_position(plant, eval_context, q_sol) - p_base))
        ok = bool(result.is_success()) and err <= tolerance * (1 + 1e-6)
        if ok:
            return True, q_sol, err
        if err < best[2]:
            best = (False, q_sol, err)
    return best


def main() -> None:
    URDF_PATH.write_text(human_urdf(DEFAULT_HEIGHT))
    print(f"wrote {URDF_PATH}")


if __name__ == "__main__":
    main()
