"""Prints the intent overlay's cost per drawing and its replay's HTML size per simulated minute.

Usage: python benchmarks/bench_overlay.py [--seconds 20]

A tiny diagram: a scripted belief (every 3.6 s a reach whose posterior narrows from 20 cm to
2 cm on a moving target over the first 1.8 s, valid only then; a gaze ray, a hand, a chosen
cube) feeds an :class:`IntentOverlay` on the default reach grid, recorded into a real Meshcat
at 30 frames/s (as ``MeshcatVisualizer`` records) and written as ``StaticHtml``. Figures only;
nothing here asserts on time.
"""

from __future__ import annotations

import argparse
import base64
import dataclasses as dc
import re
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from diagrams.layout import reach_grid
from diagrams.scenario import load_scenario
from systems.intent_overlay import IntentOverlay

REPO = Path(__file__).resolve().parents[1]
CYCLE, REACH = 3.6, 1.8  # s
N_OBJECTS = 16


class ScriptedBelief(LeafSystem):
    """Outputs of an estimator, gaze tracker and supervisor as functions of time only."""

    def __init__(self, cells: np.ndarray):
        super().__init__()
        self._cells = np.asarray(cells, dtype=float)
        n = len(self._cells)
        lo, hi = self._cells.min(axis=0), self._cells.max(axis=0)
        self._lo, self._hi = lo, hi
        self.DeclareVectorOutputPort("posterior", BasicVector(n), self._posterior)
        self.DeclareVectorOutputPort("map_target", BasicVector(3), self._map)
        self.DeclareVectorOutputPort("gaze_ray", BasicVector(6), self._gaze)
        self.DeclareVectorOutputPort("hand_position", BasicVector(3), self._hand)
        self.DeclareVectorOutputPort("chosen_cube", BasicVector(1), self._chosen)
        self.DeclareVectorOutputPort("object_positions", BasicVector(3 * N_OBJECTS), self._objects)
        self.DeclareVectorOutputPort("posterior_valid", BasicVector(1), self._valid)

    def _target(self, t: float) -> np.ndarray:
        k = int(t // CYCLE)
        u = np.array([0.5 + 0.4 * np.sin(1.7 * k), 0.5 + 0.4 * np.cos(2.3 * k), 0.0])
        p = self._lo + u * (self._hi - self._lo)
        p[2] = self._cells[0, 2]
        return p

    def _posterior(self, context, out):
        t = context.get_time()
        phase = min((t % CYCLE) / REACH, 1.0)
        sigma = 0.2 - 0.18 * phase
        d2 = np.sum((self._cells[:, :2] - self._target(t)[:2]) ** 2, axis=1)
        w = np.exp(-0.5 * d2 / sigma**2)
        out.SetFromVector(w / w.sum())

    def _map(self, context, out):
        out.SetFromVector(self._target(context.get_time()))

    def _gaze(self, context, out):
        eye = np.array([-0.6, 0.0, 0.6])
        d = self._target(context.get_time()) - eye
        out.SetFromVector(np.concatenate([eye, d / np.linalg.norm(d)]))

    def _hand(self, context, out):
        t = context.get_time()
        phase = min((t % CYCLE) / REACH, 1.0)
        start = np.array([-0.45, 0.25, 0.1])
        out.SetFromVector(start + phase * (self._target(t) - start))

    def _chosen(self, context, out):
        out.SetFromVector([float(int(context.get_time() // CYCLE) % N_OBJECTS)])

    def _objects(self, context, out):
        k = np.arange(N_OBJECTS)
        xyz = np.stack([0.05 * (k % 4), 0.3 + 0.05 * (k // 4), np.full(N_OBJECTS, 0.0225)], 1)
        out.SetFromVector(xyz.ravel())

    def _valid(self, context, out):
        out.SetFromVector([1.0 if context.get_time() % CYCLE < REACH else 0.0])


class TimedOverlay(IntentOverlay):
    """An IntentOverlay that sums the wall time of its events (benchmark only: Python state)."""

    def __init__(self, *args, **kwargs):
        self.timing = {"publish": [0, 0.0], "update": [0, 0.0]}
        super().__init__(*args, **kwargs)

    def _timed(self, key, method, *args):
        start = time.perf_counter()
        status = method(*args)
        self.timing[key][0] += 1
        self.timing[key][1] += time.perf_counter() - start
        return status

    def _update(self, context, discrete_state):
        return self._timed("update", super()._update, context, discrete_state)

    def _publish(self, context):
        return self._timed("publish", super()._publish, context)


@dc.dataclass
class OverlayRecording:
    seconds: float
    wall_s: float  # simulating with the overlay drawing and recording
    publish_ms: float  # mean cost of one drawing (the publish event), ms
    update_ms: float  # mean cost of one update (the discrete event), ms
    base_mb: float  # the replay with no recorded time
    html_mb: float
    keyframes: int  # recorded property and transform calls
    tiles: int

    @property
    def mb_per_minute(self) -> float:
        return (self.html_mb - self.base_mb) * 60.0 / self.seconds


def record_overlay(cells, seconds: float = 20.0, html: str | Path | None = None):
    """Records ``seconds`` of the scripted belief through an overlay into a fresh Meshcat."""
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    script = builder.AddSystem(ScriptedBelief(cells))
    overlay = builder.AddSystem(TimedOverlay(meshcat, cells, N_OBJECTS))
    for i in range(script.num_output_ports()):
        port = script.get_output_port(i)
        builder.Connect(port, overlay.GetInputPort(port.get_name()))
    diagram = builder.Build()
    base_mb = len(meshcat.StaticHtml()) / 1e6

    simulator = Simulator(diagram)
    meshcat.StartRecording(30.0, True)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    wall = time.perf_counter() - start
    meshcat.StopRecording()
    meshcat.PublishRecording()
    text = meshcat.StaticHtml()
    if html is not None:
        Path(html).write_text(text)
    keyframes = _count_keys(text)
    (n_pub, t_pub), (n_upd, t_upd) = overlay.timing["publish"], overlay.timing["update"]
    return OverlayRecording(
        seconds=seconds,
        wall_s=wall,
        publish_ms=1e3 * t_pub / max(n_pub, 1),
        update_ms=1e3 * t_upd / max(n_upd, 1),
        base_mb=base_mb,
        html_mb=len(text) / 1e6,
        keyframes=keyframes,
        tiles=overlay.tiling.n_tiles,
    )


def _count_keys(html: str) -> int:
    """Keyframes in the replay's animation message (-1 if msgpack is missing)."""
    try:
        import msgpack
    except ImportError:  # pragma: no cover
        return -1
    pattern = r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"'
    total = 0
    for chunk in re.findall(pattern, html):
        message = msgpack.unpackb(base64.b64decode(chunk), strict_map_key=False)
        if message.get("type") == "set_animation":
            for anim in message["animations"]:
                total += sum(len(track["keys"]) for track in anim["clip"]["tracks"])
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(REPO / "scenarios/default.yaml"))
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--html", help="also write the replay here")
    args = parser.parse_args()
    cells = reach_grid(load_scenario(args.scenario)).cells_world
    r = record_overlay(cells, args.seconds, args.html)
    print(f"{len(cells)} cells -> {r.tiles} tiles; {r.seconds:.0f} s simulated in {r.wall_s:.2f} s")
    print(f"per drawing (publish): {r.publish_ms:.3f} ms; per update: {r.update_ms:.3f} ms")
    print(
        f"replay: {r.html_mb:.2f} MB ({r.base_mb:.2f} MB without recorded time), "
        f"{r.keyframes} keyframes; {r.mb_per_minute:.2f} MB per simulated minute; "
        f"a 70 s task: about {r.base_mb + r.mb_per_minute * 70 / 60:.2f} MB"
    )


if __name__ == "__main__":
    main()
