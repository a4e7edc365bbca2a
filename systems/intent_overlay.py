"""The intent overlay: the robot's belief drawn into Meshcat so that it survives in the saved replay.

Meshcat's recording (``StartRecording`` ... ``PublishRecording``, then ``StaticHtml``) replays
transforms and properties only, never ``SetObject``: so every shape is made once at
construction and afterwards only moved (``SetTransform``), scaled (``scale``), faded
(``material.opacity``) or shown and hidden (``visible``), each call given
``time_in_recording``. When a :class:`~pydrake.geometry.MeshcatVisualizer` records
(``visualizer.StartRecording()`` starts the same Meshcat's recording at its publish rate), these
calls land in the same animation; when nothing records they only update the live view.

What is drawn, under ``/<prefix>``:

* ``heat``: the posterior as a heat map of at most about ``max_tiles`` (500) square tiles
  (:func:`tile_cells` aggregates the estimator's 1 cm cells into 3-4 cm tiles); a tile's
  opacity is its summed posterior mass over the largest tile's, quantised to ``1/levels``, and
  only tiles whose level changed are sent. The heat map is hidden while the posterior is not
  valid (``posterior_valid`` <= 0.5, e.g. outside a reach, or a non-finite posterior); with
  that port unconnected it always shows (outside a reach: the prior).
* ``map``: a sphere on the MAP target (hidden with the heat map or when the target is NaN).
* ``gaze``: a thin cylinder from the gaze origin along its direction to the plane of the grid
  cells (the grasp height); hidden when the ray is NaN or meets that plane farther than
  ``max_gaze_length`` or not at all.
* ``trail``: the measured hand over the last ``trail_seconds`` (2 s) as a ring of small spheres,
  one moved per update (a NaN measurement hides its sphere).
* ``chosen``: a translucent box around the robot's chosen cube (hidden for -1).

:data:`LEGEND` names each part with its colour; :func:`with_legend` puts it, as a small HTML
panel, into a saved replay (Meshcat draws no text).

Recorded numbers interpolate linearly between keyframes in the replay (three.js), so a tile
or a trail sphere that changes after a quiet spell also gets a "hold" keyframe with its old
value at the previous update time: the replay then steps as the live view did.

The drawing runs at ``rate`` (at most 10 Hz). A periodic discrete update computes what is to
be drawn (tile levels, marker poses, the trail ring) and keeps it, with what was drawn before,
in the Context; a periodic publish reads that state and makes the Meshcat calls (a side effect
only), stamped with the update's time. The publish at one tick draws the update of the
previous tick (Drake publishes before it updates at the same time), one period late live,
exactly on time in the recording. The numerical core (:func:`tile_cells`, :func:`tile_mass`,
:func:`opacity_levels`, :func:`changed_tiles`, :func:`ray_plane_length`) is plain numpy.

.. pydrake_system::
    name: IntentOverlay
    input_ports:
    - posterior         (n: weights over the grid cells)
    - map_target        (3)
    - gaze_ray          (6: origin, unit direction; NaN: none)
    - hand_position     (3: measured; NaN: a dropout)
    - chosen_cube       (1: the robot's chosen cube, -1 for none)
    - object_positions  (3 max_objects: stacked cube centres)
    - posterior_valid   (1, optional: > 0.5 draws the heat map; unconnected: always)
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box, Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from systems.abc_intent_estimator import STATUS_NAMES

MAX_RATE = 10.0  # Hz: the most often the overlay draws
DEFAULT_MAX_TILES = 500
DEFAULT_MIN_TILE = 0.03  # m: the smallest tile edge tried
TILE_STEP = 0.005  # m: tile edges tried, from the smallest up
_EPS_T = 1e-9

# The parts' colours (r, g, b, alpha), shared by the drawing and the legend.
HEAT_RGBA = (0.93, 0.35, 0.05, 0.5)  # alpha < 1: a transparent material (opacity animated)
MAP_RGBA = (0.8, 0.0, 0.8, 0.9)
GAZE_RGBA = (0.1, 0.5, 1.0, 0.8)
TRAIL_RGBA = (0.1, 0.1, 0.1, 0.8)
CHOSEN_RGBA = (0.1, 0.9, 0.2, 0.35)

# (folder under /<prefix>, colour, what it shows): the replay's legend and the README's.
LEGEND = (
    ("heat", HEAT_RGBA, "where the robot thinks the hand is going (darker: more probable)"),
    ("map", MAP_RGBA, "the most probable target"),
    ("gaze", GAZE_RGBA, "the person's gaze ray"),
    ("trail", TRAIL_RGBA, "the measured hand, last 2 s"),
    ("chosen", CHOSEN_RGBA, "the cube the robot is going for"),
)


# ------------------------------------------------------------------------------ plain core


@dc.dataclass(frozen=True)
class Tiling:
    """Square tiles over grid cells: ``index[i]`` is the tile of cell ``i``."""

    size: float  # tile edge, m
    index: np.ndarray  # (n,) int tile of each cell
    centres: np.ndarray  # (m, 3) world tile centres (z: the mean cell height)

    @property
    def n_tiles(self) -> int:
        return len(self.centres)


def tile_cells(
    cells_xyz,
    max_tiles: int = DEFAULT_MAX_TILES,
    min_size: float = DEFAULT_MIN_TILE,
    step: float = TILE_STEP,
) -> Tiling:
    """Groups cells into world-axis-aligned square tiles of the smallest edge (``min_size``,
    ``min_size + step``, ...) that gives at most ``max_tiles`` non-empty tiles."""
    cells = np.asarray(cells_xyz, dtype=float)
    if cells.ndim != 2 or cells.shape[1] != 3 or len(cells) == 0:
        raise ValueError(f"cells_xyz must be a non-empty (n, 3) array, got shape {cells.shape}")
    if not np.all(np.isfinite(cells)):
        raise ValueError("cells_xyz holds non-finite values")
    if max_tiles < 1 or min_size <= 0 or step <= 0:
        raise ValueError("max_tiles must be >= 1 and min_size, step > 0")
    lo = cells[:, :2].min(axis=0)
    size = float(min_size)
    while True:
        ij = np.floor((cells[:, :2] - lo) / size + 1e-9).astype(np.int64)
        keys = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
        uniq, index = np.unique(keys, return_inverse=True)
        if len(uniq) <= max_tiles:
            break
        size += step
    ny = int(ij[:, 1].max()) + 1
    tij = np.stack([uniq // ny, uniq % ny], axis=1)
    centres = np.empty((len(uniq), 3))
    centres[:, :2] = lo + (tij + 0.5) * size
    centres[:, 2] = float(cells[:, 2].mean())
    return Tiling(size=size, index=index.reshape(-1), centres=centres)


def tile_mass(index: np.ndarray, n_tiles: int, weights) -> np.ndarray:
    """Summed weight of each tile (m,); NaN weights count as zero."""
    w = np.nan_to_num(np.asarray(weights, dtype=float), nan=0.0)
    return np.bincount(index, weights=w, minlength=n_tiles)


def opacity_levels(mass, levels: int) -> np.ndarray:
    """Integer levels 0..``levels``: each mass over the largest, rounded to ``1/levels``."""
    mass = np.asarray(mass, dtype=float)
    top = float(mass.max()) if len(mass) else 0.0
    if not np.isfinite(top) or top <= 0:
        return np.zeros(len(mass))
    return np.rint(np.clip(mass / top, 0.0, 1.0) * levels)


def changed_tiles(new_levels, old_levels) -> np.ndarray:
    """Indices of tiles whose level changed (old levels < 0: never drawn, so changed)."""
    return np.flatnonzero(np.asarray(new_levels) != np.asarray(old_levels))


def ray_plane_length(origin, direction, z: float, max_length: float) -> float:
    """Distance along the unit ``direction`` from ``origin`` to the plane at height ``z``; NaN
    when the ray is not finite, points away from or along the plane, or is longer than
    ``max_length``."""
    o, d = np.asarray(origin, dtype=float), np.asarray(direction, dtype=float)
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))) or abs(d[2]) < 1e-9:
        return float("nan")
    s = (z - o[2]) / d[2]
    return float(s) if 0.0 < s <= max_length else float("nan")


def _z_to(direction: np.ndarray) -> RotationMatrix:
    """A rotation taking +z to the unit ``direction``."""
    return RotationMatrix.MakeFromOneVector(direction, 2)


# ------------------------------------------------------------------------------ LeafSystem

# State groups. Clock: [time of the last update, time of the update before] (-1: none).
# Tiles: [heat visible, heat visible drawn before, levels (m), levels before (m),
#         hold (m), last keyframe time (m)].
# Markers: per marker [visible, visible before, pose values...]: map (x y z),
#          gaze (ox oy oz dx dy dz length), chosen (x y z).
# Trail: [next slot, moved slot, old valid, old x y z, new valid, new x y z,
#         ring positions (3 K), ring valid (K)].
_T, _T_PREV = 0, 1
_VIS, _VIS_PREV = 0, 1
_MAP, _GAZE, _CHOSEN = 0, 5, 14
_MARKERS = 19
_NEXT, _MOVED, _OLD_OK, _OLD, _NEW_OK, _NEW, _RING = 0, 1, 2, 3, 6, 7, 10


class IntentOverlay(LeafSystem):
    """Draws the posterior heat map, the MAP target, the gaze ray, the hand trail and the
    robot's chosen cube into ``meshcat`` under ``/<prefix>`` (see the module docstring).

    ``grid_cells_xyz`` (n, 3) are the estimator's cells in world (at the grasp height), in the
    order of its ``posterior``; ``max_objects`` the length of ``object_positions`` / 3.
    """

    def __init__(
        self,
        meshcat,
        grid_cells_xyz,
        max_objects: int,
        rate: float = MAX_RATE,
        prefix: str = "intent",
        *,
        max_tiles: int = DEFAULT_MAX_TILES,
        levels: int = 16,
        max_opacity: float = 0.8,
        trail_seconds: float = 2.0,
        max_gaze_length: float = 3.0,
        cube_size: float = 0.045,
    ):
        super().__init__()
        if not 0 < rate <= MAX_RATE:
            raise ValueError(f"rate must be in (0, {MAX_RATE}] Hz, got {rate}")
        if max_objects < 1:
            raise ValueError(f"max_objects must be >= 1, got {max_objects}")
        if levels < 1 or not 0 < max_opacity <= 1:
            raise ValueError("levels must be >= 1 and max_opacity in (0, 1]")
        self._meshcat = meshcat
        self._tiling = tile_cells(grid_cells_xyz, max_tiles=max_tiles)
        self._n = len(self._tiling.index)
        self._m = self._tiling.n_tiles
        self._max_objects = int(max_objects)
        self._period = 1.0 / float(rate)
        self._levels = int(levels)
        self._max_opacity = float(max_opacity)
        self._k = max(1, int(round(trail_seconds * rate)))
        self._max_gaze = float(max_gaze_length)
        self._z = float(self._tiling.centres[0, 2])
        self._root = "/" + prefix.strip("/")
        self._tile_paths = [f"{self._root}/heat/{i:03d}/<object>" for i in range(self._m)]
        self._trail_paths = [f"{self._root}/trail/{k:02d}" for k in range(self._k)]
        self._make_objects(cube_size)

        self._posterior = self.DeclareVectorInputPort("posterior", self._n)
        self._map = self.DeclareVectorInputPort("map_target", 3)
        self._gaze = self.DeclareVectorInputPort("gaze_ray", 6)
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._chosen = self.DeclareVectorInputPort("chosen_cube", 1)
        self._objects = self.DeclareVectorInputPort("object_positions", 3 * self._max_objects)
        self._valid = self.DeclareVectorInputPort("posterior_valid", 1)

        m, k = self._m, self._k
        self._clock = self.DeclareDiscreteState(np.array([-1.0, -1.0]))
        tiles0 = np.concatenate([[-1.0, -1.0], -np.ones(2 * m), np.zeros(m), np.full(m, -1e9)])
        self._tiles = self.DeclareDiscreteState(tiles0)
        markers0 = np.zeros(_MARKERS)
        markers0[[_MAP, _MAP + 1, _GAZE, _GAZE + 1, _CHOSEN, _CHOSEN + 1]] = -1.0
        self._markers = self.DeclareDiscreteState(markers0)
        trail0 = np.concatenate([np.zeros(_RING), np.zeros(3 * k), np.zeros(k)])
        trail0[_MOVED] = -1.0
        self._trail = self.DeclareDiscreteState(trail0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclarePeriodicPublishEvent(self._period, 0.0, self._publish)

    # ---------------------------------------------------------------- construction

    @property
    def tiling(self) -> Tiling:
        return self._tiling

    @property
    def trail_length(self) -> int:
        return self._k

    def _make_objects(self, cube_size: float) -> None:
        mc, root = self._meshcat, self._root
        edge = 0.95 * self._tiling.size
        tile = Box(edge, edge, 0.002)
        colour = Rgba(*HEAT_RGBA)
        for i, c in enumerate(self._tiling.centres):
            path = f"{root}/heat/{i:03d}"
            mc.SetObject(path, tile, colour)
            mc.SetTransform(path, RigidTransform(c))
            mc.SetProperty(self._tile_paths[i], "material.depthWrite", False)
            mc.SetProperty(self._tile_paths[i], "material.opacity", 0.0)
        mc.SetProperty(f"{root}/heat", "visible", False)
        mc.SetObject(f"{root}/map", Sphere(0.015), Rgba(*MAP_RGBA))
        mc.SetObject(f"{root}/gaze", Cylinder(0.003, 1.0), Rgba(*GAZE_RGBA))
        mc.SetObject(f"{root}/chosen", Box(*([1.4 * cube_size] * 3)), Rgba(*CHOSEN_RGBA))
        for path in self._trail_paths:
            mc.SetObject(path, Sphere(0.006), Rgba(*TRAIL_RGBA))
            mc.SetProperty(path, "visible", False)
        for name in ("map", "gaze", "chosen"):
            mc.SetProperty(f"{root}/{name}", "visible", False)

    # ---------------------------------------------------------------- update (state only)

    def _heat_valid(self, context, posterior: np.ndarray) -> bool:
        if self._valid.HasValue(context) and self._valid.Eval(context)[0] <= 0.5:
            return False
        return bool(np.all(np.isfinite(posterior)) and posterior.sum() > 0)

    def _update(self, context, discrete_state) -> EventStatus:
        t = context.get_time()
        clock = context.get_discrete_state(self._clock).get_value()
        t_old = float(clock[_T])
        discrete_state.get_mutable_vector(self._clock).set_value(np.array([t, t_old]))

        posterior = np.asarray(self._posterior.Eval(context), dtype=float)
        heat = self._heat_valid(context, posterior)
        m = self._m
        s = context.get_discrete_state(self._tiles).get_value()
        levels, last_key = s[2 : 2 + m], s[2 + 3 * m :]
        new = opacity_levels(tile_mass(self._tiling.index, m, posterior), self._levels)
        new = new if heat else levels
        changed = new != levels
        hold = changed & (levels >= 0) & (last_key < t_old - _EPS_T)
        out = np.concatenate(
            [[float(heat), s[_VIS]], new, levels, hold, np.where(changed, t, last_key)]
        )
        discrete_state.get_mutable_vector(self._tiles).set_value(out)

        mk = context.get_discrete_state(self._markers).get_value().copy()
        target = np.asarray(self._map.Eval(context), dtype=float)
        self._set_marker(mk, _MAP, heat and bool(np.all(np.isfinite(target))), target)
        ray = np.asarray(self._gaze.Eval(context), dtype=float)
        length = ray_plane_length(ray[:3], ray[3:], self._z, self._max_gaze)
        self._set_marker(mk, _GAZE, np.isfinite(length), np.concatenate([ray, [length]]))
        c = self._chosen.Eval(context)[0]
        objects = np.asarray(self._objects.Eval(context), dtype=float).reshape(-1, 3)
        ok = bool(np.isfinite(c) and 0 <= round(c) < self._max_objects)
        p = objects[int(round(c))] if ok else np.full(3, np.nan)
        self._set_marker(mk, _CHOSEN, ok and bool(np.all(np.isfinite(p))), p)
        discrete_state.get_mutable_vector(self._markers).set_value(mk)

        tr = context.get_discrete_state(self._trail).get_value().copy()
        k = self._k
        slot = int(tr[_NEXT])
        ring = tr[_RING : _RING + 3 * k].reshape(k, 3)
        valid = tr[_RING + 3 * k :]
        hand = np.asarray(self._hand.Eval(context), dtype=float)
        hand_ok = bool(np.all(np.isfinite(hand)))
        tr[_MOVED], tr[_OLD_OK], tr[_OLD : _OLD + 3] = slot, valid[slot], ring[slot]
        tr[_NEW_OK] = float(hand_ok)
        tr[_NEW : _NEW + 3] = hand if hand_ok else ring[slot]
        ring[slot] = tr[_NEW : _NEW + 3]
        valid[slot] = float(hand_ok)
        tr[_NEXT] = (slot + 1) % k
        discrete_state.get_mutable_vector(self._trail).set_value(tr)
        return EventStatus.Succeeded()

    @staticmethod
    def _set_marker(mk: np.ndarray, at: int, visible: bool, values: np.ndarray) -> None:
        mk[at + _VIS_PREV] = mk[at + _VIS]
        mk[at + _VIS] = float(visible)
        if visible:
            mk[at + 2 : at + 2 + len(values)] = values

    # ---------------------------------------------------------------- publish (Meshcat only)

    def _publish(self, context) -> EventStatus:
        clock = context.get_discrete_state(self._clock).get_value()
        t, t_prev = float(clock[_T]), float(clock[_T_PREV])
        if t < 0:
            return EventStatus.DidNothing()
        mc, root = self._meshcat, self._root
        m = self._m
        s = context.get_discrete_state(self._tiles).get_value()
        if s[_VIS] != s[_VIS_PREV]:
            mc.SetProperty(f"{root}/heat", "visible", bool(s[_VIS] > 0.5), t)
        new, old, hold = s[2 : 2 + m], s[2 + m : 2 + 2 * m], s[2 + 2 * m : 2 + 3 * m]
        scale = self._max_opacity / self._levels
        for i in changed_tiles(new, old):
            path = self._tile_paths[i]
            if hold[i] > 0.5:
                mc.SetProperty(path, "material.opacity", float(old[i] * scale), t_prev)
            mc.SetProperty(path, "material.opacity", float(new[i] * scale), t)

        mk = context.get_discrete_state(self._markers).get_value()
        for name, at in (("map", _MAP), ("gaze", _GAZE), ("chosen", _CHOSEN)):
            path = f"{root}/{name}"
            visible = mk[at + _VIS] > 0.5
            if visible:
                v = mk[at + 2 :]
                if at == _GAZE:
                    d = v[3:6] / np.linalg.norm(v[3:6])
                    mc.SetTransform(path, RigidTransform(_z_to(d), v[:3] + 0.5 * v[6] * d), t)
                    mc.SetProperty(path, "scale", [1.0, 1.0, float(v[6])], t)
                else:
                    mc.SetTransform(path, RigidTransform(v[:3]), t)
            if mk[at + _VIS] != mk[at + _VIS_PREV]:
                mc.SetProperty(path, "visible", bool(visible), t)

        tr = context.get_discrete_state(self._trail).get_value()
        if t_prev < 0:  # the first drawing: every sphere's visibility at t
            k = self._k
            for j, path in enumerate(self._trail_paths):
                mc.SetProperty(path, "visible", bool(tr[_RING + 3 * k + j] > 0.5), t)
        slot = int(tr[_MOVED])
        path = self._trail_paths[slot]
        old_ok, new_ok = tr[_OLD_OK] > 0.5, tr[_NEW_OK] > 0.5
        if new_ok:
            if old_ok:
                mc.SetTransform(path, RigidTransform(tr[_OLD : _OLD + 3]), t_prev)
            mc.SetTransform(path, RigidTransform(tr[_NEW : _NEW + 3]), t)
        if old_ok != new_ok and t_prev >= 0:
            mc.SetProperty(path, "visible", bool(new_ok), t)
        return EventStatus.Succeeded()


def legend_html(prefix: str = "intent") -> str:
    """The overlay's legend as a fixed HTML panel (bottom left): a colour swatch, the part's
    folder in Meshcat's scene tree (``/<prefix>/<part>``) and what it shows, per part."""
    rows = []
    for name, (r, g, b, _a), text in LEGEND:
        colour = f"rgb({round(255 * r)}, {round(255 * g)}, {round(255 * b)})"
        rows.append(
            f'<div><span style="display:inline-block;width:14px;height:14px;'
            f'background:{colour};margin-right:8px;vertical-align:-2px"></span>'
            f"<b>{name}</b>: {text}</div>"
        )
    return (
        '<div id="hrc-intent-legend" style="position:fixed;left:12px;bottom:12px;z-index:10;'
        "background:rgba(255,255,255,0.88);padding:8px 12px;border-radius:4px;"
        'font:14px/1.5 sans-serif;color:#111;pointer-events:none">'
        f"<div><b>/{prefix.strip('/')}</b>: the robot's belief</div>" + "".join(rows) + "</div>"
    )


def with_legend(html: str, prefix: str = "intent") -> str:
    """Meshcat's static replay ``html`` with :func:`legend_html` added before ``</body>``."""
    at = html.rfind("</body>")
    at = len(html) if at < 0 else at
    return html[:at] + legend_html(prefix) + "\n" + html[at:]


def add_intent_overlay(
    builder,
    meshcat,
    estimator,
    *,
    gaze_ray,
    hand_position,
    chosen_cube,
    object_positions,
    max_objects: int,
    rate: float = MAX_RATE,
    prefix: str = "intent",
    name: str = "intent_overlay",
) -> IntentOverlay:
    """Adds an :class:`IntentOverlay` fed by an ``AbcIntentEstimator`` (its ``posterior``,
    ``map_target``, and ``estimator_status[0]`` "reaching" as ``posterior_valid``, so the heat
    map shows during reaches only) and the given output ports (``gaze_ray`` (6),
    ``hand_position`` (3, measured), ``chosen_cube`` (1), ``object_positions``
    (3 max_objects)). Add it after the estimator and before ``builder.Build()``; it records
    whenever the visualizer records.
    """
    from pydrake.systems.primitives import MatrixGain

    if STATUS_NAMES[0] != "reaching":
        raise RuntimeError("estimator_status[0] is no longer 'reaching'")
    cells = estimator.abc.cells
    overlay = builder.AddNamedSystem(
        name, IntentOverlay(meshcat, cells, max_objects, rate=rate, prefix=prefix)
    )
    builder.Connect(estimator.GetOutputPort("posterior"), overlay.GetInputPort("posterior"))
    builder.Connect(estimator.GetOutputPort("map_target"), overlay.GetInputPort("map_target"))
    status = estimator.GetOutputPort("estimator_status")
    pick = np.zeros((1, status.size()))
    pick[0, 0] = 1.0
    reaching = builder.AddNamedSystem(f"{name}_reaching", MatrixGain(pick))
    builder.Connect(status, reaching.get_input_port())
    builder.Connect(reaching.get_output_port(), overlay.GetInputPort("posterior_valid"))
    for port, source in (
        ("gaze_ray", gaze_ray),
        ("hand_position", hand_position),
        ("chosen_cube", chosen_cube),
        ("object_positions", object_positions),
    ):
        builder.Connect(source, overlay.GetInputPort(port))
    return overlay
