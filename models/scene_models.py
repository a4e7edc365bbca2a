"""The passive scene models: table, open-top box and the cube set.

Each model is written by a function of its dimensions so a scenario can change them; the files
under ``models/urdf/`` are these functions' output for the default dimensions (a test keeps them
equal), and :func:`add_model` loads a model by its ``package://hrc_models/...`` URL whenever the
requested text equals the shipped file, so default scenes never parse generated strings.

Run ``python -m models.scene_models`` to rewrite the default files.
"""

from __future__ import annotations

import colorsys

from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import ModelInstanceIndex

from models import URDF_DIR

MODELS_DIR = URDF_DIR
PACKAGE_NAME = "hrc_models"

DEFAULT_TABLE_SIZE = (0.9, 1.2)  # x (human to robot) and y extent of the table top, m
DEFAULT_TABLE_HEIGHT = 0.90  # table top above the floor, m
TABLE_THICKNESS = 0.04  # m
DEFAULT_BOX_INNER = (0.26, 0.26, 0.10)  # inner x, y and depth of the open-top box, m
BOX_WALL = 0.008  # wall and floor thickness, m
DEFAULT_CUBE_SIZE = 0.045  # edge length, m (hand-sized cubes, 4-5 cm)
DEFAULT_CUBE_MASS = 0.07  # kg (a 4.5 cm cube of ABS-like plastic, partly hollow)
MAX_CUBES = 16


def make_parser(plant) -> Parser:
    """A parser that knows the ``hrc_models`` package."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


def add_model(parser: Parser, file_name: str, text: str) -> ModelInstanceIndex:
    """Adds the model ``text``: by package URL when it equals the shipped ``file_name``."""
    shipped = MODELS_DIR / file_name
    if shipped.exists() and shipped.read_text() == text:
        (instance,) = parser.AddModels(url=f"package://{PACKAGE_NAME}/{file_name}")
    else:
        (instance,) = parser.AddModelsFromString(text, "urdf")
    return instance


def _inertia_box(mass: float, sx: float, sy: float, sz: float) -> str:
    ixx = mass * (sy * sy + sz * sz) / 12.0
    iyy = mass * (sx * sx + sz * sz) / 12.0
    izz = mass * (sx * sx + sy * sy) / 12.0
    return f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'


def _box_geometry(name: str, xyz, size, rgba: str, collision: bool = True) -> str:
    x, y, z = xyz
    sx, sy, sz = size
    origin = f'<origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>'
    geom = f'<geometry><box size="{sx:.6g} {sy:.6g} {sz:.6g}"/></geometry>'
    out = (
        f'    <visual name="{name}_visual">{origin}{geom}'
        f'<material name="{name}_material"><color rgba="{rgba}"/></material></visual>\n'
    )
    if collision:
        out += f'    <collision name="{name}_collision">{origin}{geom}</collision>\n'
    return out


def table_urdf(size=DEFAULT_TABLE_SIZE, height: float = DEFAULT_TABLE_HEIGHT) -> str:
    """The table: its link frame at the centre of the top surface (the world origin)."""
    sx, sy = size
    legs = ""
    leg = 0.05
    leg_len = height - TABLE_THICKNESS
    for i, (px, py) in enumerate(
        [
            (sx / 2 - leg, sy / 2 - leg),
            (sx / 2 - leg, -sy / 2 + leg),
            (-sx / 2 + leg, sy / 2 - leg),
            (-sx / 2 + leg, -sy / 2 + leg),
        ]
    ):
        legs += _box_geometry(
            f"leg{i}",
            (px, py, -TABLE_THICKNESS - leg_len / 2),
            (leg, leg, leg_len),
            "0.35 0.25 0.18 1",
            collision=False,
        )
    return (
        '<?xml version="1.0"?>\n'
        '<robot name="table">\n'
        '  <link name="table_top">\n'
        '    <inertial><mass value="30"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>\n'
        + _box_geometry(
            "top", (0, 0, -TABLE_THICKNESS / 2), (sx, sy, TABLE_THICKNESS), "0.72 0.58 0.42 1"
        )
        + legs
        + "  </link>\n</robot>\n"
    )


def box_urdf(inner=DEFAULT_BOX_INNER, wall: float = BOX_WALL) -> str:
    """The open-top box: its link frame at the centre of its bottom face (on the table)."""
    ix, iy, depth = inner
    ox, oy = ix + 2 * wall, iy + 2 * wall
    h = depth + wall
    rgba = "0.55 0.42 0.28 1"
    body = _box_geometry("floor", (0, 0, wall / 2), (ox, oy, wall), rgba)
    body += _box_geometry("wall_px", (ix / 2 + wall / 2, 0, h / 2), (wall, oy, h), rgba)
    body += _box_geometry("wall_nx", (-ix / 2 - wall / 2, 0, h / 2), (wall, oy, h), rgba)
    body += _box_geometry("wall_py", (0, iy / 2 + wall / 2, h / 2), (ix, wall, h), rgba)
    body += _box_geometry("wall_ny", (0, -iy / 2 - wall / 2, h / 2), (ix, wall, h), rgba)
    return (
        '<?xml version="1.0"?>\n'
        '<robot name="box">\n'
        '  <link name="box">\n'
        f'    <inertial><origin xyz="0 0 {h / 3:.6g}"/><mass value="0.8"/>'
        f"{_inertia_box(0.8, ox, oy, h)}</inertial>\n" + body + "  </link>\n</robot>\n"
    )


def cube_color(index: int) -> str:
    """A distinct colour per cube: hues spread evenly, alternating two brightness levels."""
    hue = (index * 0.618034) % 1.0
    value = 0.95 if index % 2 == 0 else 0.7
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, value)
    return f"{r:.3f} {g:.3f} {b:.3f} 1"


def cube_urdf(index: int, size: float = DEFAULT_CUBE_SIZE, mass: float = DEFAULT_CUBE_MASS) -> str:
    """Cube ``index`` of the set (model ``cube_XX``, body ``cube_XX``, frame at its centre).

    Collision geometry is the box itself plus eight tiny spheres at its corners, which give
    point contact a stable four-point support on the table.
    """
    name = f"cube_{index:02d}"
    h = size / 2
    corners = ""
    for k, (sx, sy, sz) in enumerate(
        [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
    ):
        corners += (
            f'    <collision name="corner{k}"><origin xyz="{sx * (h - 1e-4):.6g} '
            f'{sy * (h - 1e-4):.6g} {sz * (h - 1e-4):.6g}"/>'
            '<geometry><sphere radius="1e-4"/></geometry></collision>\n'
        )
    return (
        '<?xml version="1.0"?>\n'
        f'<robot name="{name}">\n'
        f'  <link name="{name}">\n'
        f'    <inertial><mass value="{mass:.6g}"/>{_inertia_box(mass, size, size, size)}'
        "</inertial>\n"
        + _box_geometry(name, (0, 0, 0), (size, size, size), cube_color(index))
        + corners
        + "  </link>\n</robot>\n"
    )


def default_files() -> dict[str, str]:
    files = {"table.urdf": table_urdf(), "box.urdf": box_urdf()}
    for i in range(MAX_CUBES):
        files[f"cubes/cube_{i:02d}.urdf"] = cube_urdf(i)
    return files


def write_default_files() -> None:
    for name, text in default_files().items():
        path = MODELS_DIR / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


if __name__ == "__main__":
    write_default_files()
