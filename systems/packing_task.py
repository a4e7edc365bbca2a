"""The packing task's shared vocabulary: phase and command codes, the agent status layout, the box.

Every agent controller (the robot's :class:`~systems.ur5e_differential_ik.Ur5eDifferentialIk`,
the :class:`~systems.simulated_human.SimulatedHuman`) publishes the same status vector, every
supervisor sends the robot the same task command, and the task logger reads both; the codes live
here so they agree.

Phases of one pick-and-place: reach, grasp, transport, release, retreat; idle in between (at
home).

Agent status, a vector of ``STATUS_SIZE`` entries:

====  ================  =============================================================
 [0]  ``phase``         phase code (``IDLE`` .. ``RETREAT``)
 [1]  ``cube``          the cube this phase is about (the target), or -1
 [2]  ``phase_start``   simulated time the current phase began, s (exact, for the logger)
 [3]  ``done``          1 when the agent is idle at home with no task pending, else 0
 [4]  ``held``          the cube the agent holds now, or -1
 [5]  ``waiting``       1 while the robot holds a lifted cube waiting for ``PICK_AND_PLACE``
====  ================  =============================================================

Robot task command, a vector of ``COMMAND_SIZE`` entries ``[action, cube]``:

* ``NONE`` (0): no new task; a cycle under way carries on as far as its command allows.
* ``PICK`` (1): reach for ``cube``, grasp it, lift it and wait above it, holding it.
* ``PICK_AND_PLACE`` (2): pick ``cube`` (or carry on with the cube held after ``PICK``), place it
  in the box, retreat home.
* ``ABORT`` (3): before the grasp has closed, give up the cube and retreat home; ignored later.

A command starts a new cycle only while the robot is idle and only when it differs from the last
command it accepted; to repeat the same command, send ``NONE`` for one control period first.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

IDLE, REACH, GRASP, TRANSPORT, RELEASE, RETREAT = range(6)
PHASE_NAMES = ("idle", "reach", "grasp", "transport", "release", "retreat")

STATUS_PHASE, STATUS_CUBE, STATUS_PHASE_START, STATUS_DONE, STATUS_HELD, STATUS_WAITING = range(6)
STATUS_SIZE = 6

NONE, PICK, PICK_AND_PLACE, ABORT = range(4)
COMMAND_SIZE = 2


def agent_status(
    phase: int, cube: float, phase_start: float, done: bool, held: float, waiting: bool
) -> np.ndarray:
    """The agent status vector (the layout above) of one agent."""
    return np.array(
        [phase, cube, phase_start, 1.0 if done else 0.0, float(held), 1.0 if waiting else 0.0]
    )


def idle_status(phase_start: float = 0.0) -> np.ndarray:
    """The status of an agent idle at home holding nothing."""
    return agent_status(IDLE, -1.0, phase_start, True, -1.0, False)


@dc.dataclass(frozen=True)
class BoxRegion:
    """The open-top box: inner footprint (centre, yaw, inner x/y size), floor top and rim heights."""

    center: tuple[float, float]
    yaw: float
    inner_size: tuple[float, float]
    floor_z: float
    rim_z: float

    def to_box_frame(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) points (N, 2) in the box's own axes, relative to its centre."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        d = np.atleast_2d(xy) - np.asarray(self.center)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def contains(self, positions: np.ndarray) -> np.ndarray:
        """Whether each cube centre (N, 3) lies over the inner footprint and below the rim."""
        p = np.atleast_2d(positions)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = p[:, 0] - self.center[0], p[:, 1] - self.center[1]
        return (
            (np.abs(c * dx + s * dy) <= self.inner_size[0] / 2)
            & (np.abs(c * dy - s * dx) <= self.inner_size[1] / 2)
            & (p[:, 2] < self.rim_z)
        )

    def in_zone(self, point, margin: float, height: float) -> bool:
        """Whether ``point`` (3,) lies in the box zone: over the inner footprint grown by
        ``margin`` on every side, and at most ``height`` above the table top (z = 0)."""
        x, y, z = point
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.center[0], y - self.center[1]
        return bool(
            abs(c * dx + s * dy) <= self.inner_size[0] / 2 + margin
            and abs(c * dy - s * dx) <= self.inner_size[1] / 2 + margin
            and z <= height
        )

    def slots_per_side(self, cube_size: float, min_gap: float = 0.3) -> int:
        """How many box-aligned cubes fit along the box's shorter side with gaps of at least
        ``min_gap`` cube sizes between them and from the walls (4 for 4.5 cm cubes in 26 cm)."""
        return max(1, int(min(self.inner_size) / ((1.0 + min_gap) * cube_size)))

    def slots(self, cube_size: float, count: int) -> np.ndarray:
        """(per_side^2 * layers, 3) cube-centre places for ``count`` box-aligned cubes, bottom
        layer first: a square grid of :meth:`slots_per_side` per side, centred in the inner
        footprint at an even pitch, with as many layers as ``count`` needs (one for 16 cubes
        in the default box). Upper-layer centres sit one cube above the lower ones.
        """
        per_side = self.slots_per_side(cube_size)
        layers = max(1, -(-count // (per_side * per_side)))
        ix, iy = self.inner_size
        pitch = min(ix, iy) / per_side
        offsets = (np.arange(per_side) - (per_side - 1) / 2) * pitch
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rows = []
        for layer in range(layers):
            z = self.floor_z + cube_size / 2 + layer * cube_size
            for u in offsets:
                for v in offsets:
                    rows.append([self.center[0] + c * u - s * v, self.center[1] + s * u + c * v, z])
        return np.asarray(rows)


def free_slot(
    slots: np.ndarray, positions: np.ndarray, cube_size: float, per_layer: int
) -> int | None:
    """The first slot no cube occupies whose lower neighbour (if any) is occupied; None if full.

    A slot is occupied when a cube centre lies within one cube size of it horizontally and
    within half a cube vertically.
    """
    p = np.atleast_2d(positions)[:, :3]
    horizontal = np.linalg.norm(p[None, :, :2] - slots[:, None, :2], axis=2)
    vertical = np.abs(p[None, :, 2] - slots[:, None, 2])
    occupied = np.any((horizontal < cube_size) & (vertical < 0.5 * cube_size), axis=1)
    for k in range(len(slots)):
        if occupied[k]:
            continue
        if k >= per_layer and not occupied[k - per_layer]:
            continue
        return k
    return None
