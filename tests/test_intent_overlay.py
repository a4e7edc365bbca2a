"""The intent overlay: tiling, quantisation, only changed tiles sent, 10 Hz, and the replay size."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.layout import reach_grid
from diagrams.scenario import load_scenario
from systems import intent_overlay as io

REPO = Path(__file__).resolve().parents[1]


class FakeMeshcat:
    """Records the calls an IntentOverlay makes: (kind, path, property, value, time)."""

    def __init__(self):
        self.calls = []

    def SetObject(self, path, shape, rgba=None):
        self.calls.append(("object", path, None, None, None))

    def SetTransform(self, path, X, time_in_recording=None):
        self.calls.append(("transform", path, None, X.translation().copy(), time_in_recording))

    def SetProperty(self, path, prop, value, time_in_recording=None):
        self.calls.append(("property", path, prop, value, time_in_recording))

    def timed(self, kind=None, prop=None):
        return [
            c
            for c in self.calls
            if c[4] is not None
            and (kind is None or c[0] == kind)
            and (prop is None or c[2] == prop)
        ]

    def clear(self):
        self.calls.clear()


def square_cells(n_side=20, spacing=0.01, z=0.02):
    """n_side^2 cells of 1 cm in a square from the origin."""
    ij = np.argwhere(np.ones((n_side, n_side), dtype=bool))
    return np.concatenate([ij * spacing, np.full((len(ij), 1), z)], axis=1)


def make(cells=None, max_objects=3, **kw):
    cells = square_cells() if cells is None else cells
    mc = FakeMeshcat()
    overlay = io.IntentOverlay(mc, cells, max_objects, **kw)
    context = overlay.CreateDefaultContext()
    n = len(cells)
    overlay.GetInputPort("posterior").FixValue(context, np.full(n, 1.0 / n))
    overlay.GetInputPort("map_target").FixValue(context, cells[0])
    overlay.GetInputPort("gaze_ray").FixValue(context, [0.0, 0.0, 0.5, 0.0, 0.0, -1.0])
    overlay.GetInputPort("hand_position").FixValue(context, [0.1, 0.1, 0.1])
    overlay.GetInputPort("chosen_cube").FixValue(context, [-1.0])
    overlay.GetInputPort("object_positions").FixValue(context, np.arange(3.0 * max_objects))
    return mc, overlay, context


def run(overlay, context, t_end):
    sim = Simulator(overlay, context)
    sim.Initialize()
    sim.AdvanceTo(t_end)
    return sim


# ----------------------------------------------------------------------------- plain core


def test_default_reach_grid_makes_at_most_500_tiles_of_3_to_4_cm():
    grid = reach_grid(load_scenario(REPO / "scenarios/default.yaml"))
    cells = grid.cells_world
    tiling = io.tile_cells(cells)
    assert len(cells) > 3000
    assert 100 < tiling.n_tiles <= 500
    assert 0.03 <= tiling.size <= 0.04
    # every cell lies inside its tile's square
    d = np.abs(cells[:, :2] - tiling.centres[tiling.index, :2])
    assert np.all(d <= tiling.size / 2 + 1e-9)
    assert np.allclose(tiling.centres[:, 2], cells[0, 2])


def test_tile_size_grows_until_the_count_fits():
    cells = square_cells(40)  # 40 cm square: 3 cm tiles give 14^2 = 196
    assert io.tile_cells(cells, max_tiles=500).size == pytest.approx(0.03)
    small = io.tile_cells(cells, max_tiles=50)
    assert small.n_tiles <= 50 and small.size > 0.05
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        io.tile_cells(np.zeros((4, 2)))


def test_tile_mass_conserves_the_posterior_mass():
    cells = square_cells(20)
    tiling = io.tile_cells(cells)
    rng = np.random.default_rng(0)
    w = rng.random(len(cells))
    w /= w.sum()
    mass = io.tile_mass(tiling.index, tiling.n_tiles, w)
    assert mass.shape == (tiling.n_tiles,)
    assert mass.sum() == pytest.approx(1.0)
    # a corner tile (3 x 3 cells at the origin) sums exactly those cells
    corner = tiling.index[0]
    in_corner = np.all(cells[:, :2] < 0.03 - 1e-9, axis=1)
    assert mass[corner] == pytest.approx(w[in_corner].sum())


def test_opacity_levels_quantise_relative_mass_and_changes_are_detected():
    levels = io.opacity_levels([0.0, 0.5, 1.0, 0.26, 2.0], 16)
    assert levels.tolist() == [0, 4, 8, 2, 16]
    assert io.opacity_levels([0.0, 0.0], 16).tolist() == [0, 0]
    assert io.changed_tiles([1, 2, 3], [1, 5, -1]).tolist() == [1, 2]


def test_ray_plane_length_meets_the_grasp_plane_or_is_nan():
    s = io.ray_plane_length([0, 0, 1.0], [0, 0.6, -0.8], 0.2, 3.0)
    assert s == pytest.approx(1.0)
    assert np.isnan(io.ray_plane_length([0, 0, 1.0], [0, 0.6, 0.8], 0.2, 3.0))
    assert np.isnan(io.ray_plane_length([0, 0, 1.0], [0, 0, -1.0], 0.2, 0.5))
    assert np.isnan(io.ray_plane_length([np.nan, 0, 1.0], [0, 0, -1.0], 0.2, 3.0))


# ----------------------------------------------------------------------------- LeafSystem


def opacity_calls(mc):
    return mc.timed("property", "material.opacity")


def test_first_draw_sends_every_tile_then_only_changed_ones():
    cells = square_cells(20)
    mc, overlay, context = make(cells)
    tiling = overlay.tiling
    a, b = tiling.index[0], tiling.index[-1]  # two different tiles
    in_a, in_b = tiling.index == a, tiling.index == b
    w = np.zeros(len(cells))
    w[in_b] = 1.0 / in_b.sum()  # tile b holds the largest mass (1) throughout
    w[in_a] = 0.25 / in_a.sum()
    port = overlay.GetInputPort("posterior")
    port.FixValue(context, w)
    sim = run(overlay, context, 0.25)  # updates at 0, 0.1, 0.2; draws of 0 and 0.1
    first = opacity_calls(mc)
    assert len(first) == tiling.n_tiles  # every tile at t = 0, nothing after (no change)
    assert {c[4] for c in first} == {0.0}
    values = {c[1]: c[3] for c in first}
    assert values[overlay._tile_paths[b]] == pytest.approx(0.8)
    assert values[overlay._tile_paths[a]] == pytest.approx(0.8 * 4 / 16)
    mc.clear()
    w2 = w.copy()
    w2[in_a] = 0.5 / in_a.sum()  # only tile a changes: 4/16 -> 8/16
    port.FixValue(context, w2)
    sim.AdvanceTo(0.55)
    sent = opacity_calls(mc)
    assert {c[1] for c in sent} == {overlay._tile_paths[a]}
    # a hold keyframe with the old value at the previous update, then the new value
    assert [(c[4], c[3]) for c in sent] == [
        (pytest.approx(0.2), pytest.approx(0.2)),
        (pytest.approx(0.3), pytest.approx(0.4)),
    ]
    # a change inside one quantisation step is not sent
    mc.clear()
    w3 = w2.copy()
    w3[in_a] = 0.51 / in_a.sum()
    port.FixValue(context, w3)
    sim.AdvanceTo(0.95)
    assert opacity_calls(mc) == []


def test_heat_map_hides_while_the_posterior_is_not_valid():
    mc, overlay, context = make()
    valid = overlay.GetInputPort("posterior_valid")
    valid.FixValue(context, [0.0])
    sim = run(overlay, context, 0.35)
    heat = [c for c in mc.timed("property", "visible") if c[1].endswith("/heat")]
    assert [c[3] for c in heat] == [False]
    assert opacity_calls(mc) == []
    assert not any(c[1] == "/intent/map" for c in mc.timed("transform"))
    valid.FixValue(context, [1.0])
    sim.AdvanceTo(0.55)
    heat = [c for c in mc.timed("property", "visible") if c[1].endswith("/heat")]
    assert [c[3] for c in heat] == [False, True]
    assert len(opacity_calls(mc)) == overlay.tiling.n_tiles
    maps = [c for c in mc.timed("transform") if c[1] == "/intent/map"]
    assert len(maps) >= 1 and np.allclose(maps[-1][3], square_cells()[0])


def test_draws_at_most_ten_times_a_second_and_rejects_faster_rates():
    with pytest.raises(ValueError, match="rate"):
        make(rate=30.0)
    mc, overlay, context = make()
    hand = overlay.GetInputPort("hand_position")
    sim = Simulator(overlay, context)
    sim.Initialize()
    for k in range(1, 61):  # the hand moves every 1/30 s for 2 s
        hand.FixValue(context, [0.01 * k, 0.0, 0.1])
        sim.AdvanceTo(k / 30.0)
    times = sorted({c[4] for c in mc.timed()})
    assert len(times) <= 21
    assert np.all(np.diff(times) >= 0.1 - 1e-9)


def test_trail_reuses_a_ring_of_spheres_and_hides_dropouts():
    mc, overlay, context = make(rate=10.0, trail_seconds=0.5)
    k = overlay.trail_length
    assert k == 5
    hand = overlay.GetInputPort("hand_position")
    sim = Simulator(overlay, context)
    sim.Initialize()
    for step in range(12):
        p = [np.nan] * 3 if step == 7 else [0.01 * step, 0.0, 0.1]
        hand.FixValue(context, p)
        sim.AdvanceTo(0.1 * step + 0.05)
    trail = [c for c in mc.timed("transform") if "/trail/" in c[1]]
    paths = {c[1] for c in trail}
    assert len(paths) == k
    # slot 0 held 0.0 m (update at 0), then 0.05 m (update at 0.5), then 0.10 m (update at 1.0)
    slot0 = [(round(c[4], 6), round(c[3][0], 6)) for c in trail if c[1].endswith("/00")]
    assert slot0 == [(0.0, 0.0), (0.4, 0.0), (0.5, 0.05), (0.9, 0.05), (1.0, 0.1)]
    hidden = [c for c in mc.timed("property", "visible") if c[1].endswith("/trail/02")]
    assert [c[3] for c in hidden][-1] is False  # slot 2 took the dropout of update 7


def test_chosen_cube_halo_follows_the_cube_and_hides_for_none():
    mc, overlay, context = make(max_objects=3)
    chosen = overlay.GetInputPort("chosen_cube")
    objects = np.array([[0, 0, 0.02], [0.1, 0, 0.02], [0.2, 0.1, 0.02]], dtype=float)
    overlay.GetInputPort("object_positions").FixValue(context, objects.ravel())
    chosen.FixValue(context, [2.0])
    sim = run(overlay, context, 0.15)
    halo = [c for c in mc.timed("transform") if c[1] == "/intent/chosen"]
    assert np.allclose(halo[-1][3], objects[2])
    chosen.FixValue(context, [-1.0])
    sim.AdvanceTo(0.35)
    vis = [c[3] for c in mc.timed("property", "visible") if c[1] == "/intent/chosen"]
    assert vis == [True, False]


def test_gaze_ray_reaches_the_grasp_plane():
    mc, overlay, context = make()
    overlay.GetInputPort("gaze_ray").FixValue(context, [0.0, 0.0, 0.52, 0.6, 0.0, -0.8])
    run(overlay, context, 0.15)
    (pose,) = [c for c in mc.timed("transform") if c[1] == "/intent/gaze"]
    (scale,) = [c for c in mc.timed("property", "scale") if c[1] == "/intent/gaze"]
    assert scale[3][2] == pytest.approx(0.625)  # (0.52 - 0.02) / 0.8
    assert np.allclose(pose[3], [0.5 * 0.625 * 0.6, 0.0, 0.52 - 0.5 * 0.625 * 0.8])


def test_two_contexts_and_reinitialising_draw_the_same():
    mc, overlay, context = make()
    run(overlay, context, 0.45)
    first = list(mc.timed())
    mc.clear()
    other = overlay.CreateDefaultContext()
    for i in range(overlay.num_input_ports()):
        port = overlay.get_input_port(i)
        if port.HasValue(context):
            port.FixValue(other, port.Eval(context))
    run(overlay, other, 0.45)
    assert len(mc.timed()) == len(first)
    assert [c[:3] + (c[4],) for c in mc.timed()] == [c[:3] + (c[4],) for c in first]


def test_bad_sizes_are_rejected():
    with pytest.raises(ValueError, match="max_objects"):
        io.IntentOverlay(FakeMeshcat(), square_cells(), 0)
    with pytest.raises(ValueError, match="non-finite"):
        io.IntentOverlay(FakeMeshcat(), np.full((3, 3), np.nan), 2)


# ----------------------------------------------------------------------------- the replay


@pytest.mark.slow
def test_recorded_replay_of_20_s_stays_small():
    from benchmarks.bench_overlay import record_overlay

    grid = reach_grid(load_scenario(REPO / "scenarios/default.yaml"))
    res = record_overlay(grid.cells_world, seconds=20.0)
    assert res.html_mb < 25.0
    # a 70 s task: the empty scene plus 70 s at the measured rate
    assert res.base_mb + res.mb_per_minute * 70.0 / 60.0 < 10.0
    assert res.keyframes > 0


def _animation(html: str) -> dict:
    """The replay's set_animation message (path -> track name -> key frames)."""
    import base64
    import re

    msgpack = pytest.importorskip("msgpack")
    pattern = r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"'
    for chunk in re.findall(pattern, html):
        message = msgpack.unpackb(base64.b64decode(chunk), strict_map_key=False)
        if message.get("type") == "set_animation":
            return {
                a["path"]: {t["name"]: [k["time"] for k in t["keys"]] for t in a["clip"]["tracks"]}
                for a in message["animations"]
            }
    return {}


def test_overlay_keys_land_in_the_visualizers_recording():
    from pydrake.geometry import (
        Meshcat,
        MeshcatParams,
        MeshcatVisualizer,
        MeshcatVisualizerParams,
        SceneGraph,
    )
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    cells = square_cells(20)
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    params = MeshcatVisualizerParams(publish_period=1.0 / 30.0)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    overlay = builder.AddSystem(io.IntentOverlay(meshcat, cells, 2))
    values = {
        "posterior": np.full(len(cells), 1.0 / len(cells)),
        "map_target": cells[5],
        "gaze_ray": [0.0, 0.0, 0.5, 0.0, 0.0, -1.0],
        "hand_position": [0.1, 0.1, 0.1],
        "chosen_cube": [1.0],
        "object_positions": [0.0, 0.0, 0.02, 0.1, 0.1, 0.02],
    }
    for name, value in values.items():
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), overlay.GetInputPort(name))
    simulator = Simulator(builder.Build())
    visualizer.StartRecording(True)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    animation = _animation(meshcat.StaticHtml())
    # 30 frames/s (the visualizer's rate): the overlay's 10 Hz draws are every third frame
    assert animation["/intent/map"][".position"] == list(range(0, 28, 3))
    assert animation["/intent/chosen"][".visible"] == [0]
    assert animation["/intent/heat"][".visible"] == [0]
    assert animation["/intent/heat/000/<object>"][".material.opacity"] == [0]
    assert animation["/intent/gaze"][".scale"] == list(range(0, 28, 3))


@pytest.mark.slow
def test_add_intent_overlay_wires_an_estimator_and_hides_the_heat_map_outside_a_reach():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from diagrams.adapters import grid_abc_for
    from systems.abc_intent_estimator import AbcIntentEstimator

    scenario = load_scenario(REPO / "scenarios/default.yaml")
    builder = DiagramBuilder()
    estimator = builder.AddSystem(AbcIntentEstimator(grid_abc_for(scenario), max_objects=16))

    def source(value):
        system = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        return system.get_output_port()

    hand = source([-0.45, 0.25, 0.05])  # a hand at rest: no reach onset
    builder.Connect(hand, estimator.GetInputPort("hand_position"))
    mc = FakeMeshcat()
    overlay = io.add_intent_overlay(
        builder,
        mc,
        estimator,
        gaze_ray=source([-0.6, 0.0, 0.6, 0.6, 0.0, -0.8]),
        hand_position=hand,
        chosen_cube=source([-1.0]),
        object_positions=source(np.zeros(48)),
        max_objects=16,
    )
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    simulator.AdvanceTo(0.5)
    heat = [c[3] for c in mc.timed("property", "visible") if c[1] == "/intent/heat"]
    assert heat == [False]
    assert opacity_calls(mc) == []
    assert overlay.tiling.n_tiles <= 500
    assert any(c[1] == "/intent/gaze" for c in mc.timed("transform"))


def test_legend_names_every_part_in_its_drawn_colour():
    class ColourMeshcat(FakeMeshcat):
        def SetObject(self, path, shape, rgba=None):
            super().SetObject(path, shape, rgba)
            self.colours[path.split("/")[2]] = (rgba.r(), rgba.g(), rgba.b(), rgba.a())

    mc = ColourMeshcat()
    mc.colours = {}
    io.IntentOverlay(mc, square_cells(), 3)
    parts = {"heat", "map", "gaze", "trail", "chosen"}
    assert {name for name, _, _ in io.LEGEND} == set(mc.colours) == parts
    for name, rgba, _text in io.LEGEND:
        assert mc.colours[name] == pytest.approx(rgba), name
    html = io.with_legend("<html><body><div id='meshcat-pane'></div></body></html>")
    legend = html[html.index('id="hrc-intent-legend"') :]
    assert html.endswith("</body></html>") and legend.index("</div>") < legend.index("</body>")
    for name, (r, g, b, _a), text in io.LEGEND:
        assert f"background:rgb({round(255 * r)}, {round(255 * g)}, {round(255 * b)})" in html
        assert f"<b>{name}</b>: {text}" in html
