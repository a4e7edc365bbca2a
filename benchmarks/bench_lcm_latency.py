"""Per-frame latency of ``hrc serve``: the last sensor message of a frame published -> the
service's ``HRC_INTENT`` reply to that frame received, over UDP multicast on this host.

A reach (0.5 s at rest at the hand's home, 0.8 s to the first cube, 0.7 s holding) is played at
30 Hz in real time, repeated, for ``--seconds``; idle, then with one core kept busy by a
spinning subprocess. Prints the median and the 99th percentile (ms) and how many frames were
inside a detected reach.

    python benchmarks/bench_lcm_latency.py [--scenario scenarios/test_collab_6.yaml] [--seconds 10]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
from pydrake.lcm import DrakeLcm

from diagrams import layout
from diagrams.adapters import person_pose
from diagrams.human_side import home_hand_position
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.lcm_sensors import CHANNELS, STREAMS, decode_signal, encode_signal

URL = "udpm://239.255.76.67:7791?ttl=0"
PERIOD = 1 / 30


def reach_frames(scenario, count=60):
    n = scenario.scene.cube_count
    home = home_hand_position(scenario)
    x, y, _ = layout.cube_layout(scenario)[0]
    target = np.array([x, y, scenario.scene.cube_size / 2])
    objects = np.full(4 * n, np.nan)
    for i, (cx, cy, _) in enumerate(layout.cube_layout(scenario)):
        objects[3 * i : 3 * i + 3] = cx, cy, scenario.scene.cube_size / 2
        objects[3 * n + i] = 1.0
    out = []
    for k in range(count):
        s = np.clip((k * PERIOD - 0.5) / 0.8, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        out.append(
            {
                "hand": home + s * (target - home),
                "gaze": np.full(6, np.nan),
                "torso": person_pose(scenario),
                "objects": objects,
            }
        )
    return out


def measure(lcm, frames, seconds, first_frame):
    sent, got, status = {}, {}, {}

    def on_intent(data):
        t, _ = decode_signal(data)
        got.setdefault(round(t / PERIOD), time.perf_counter())

    def on_status(data):
        t, v = decode_signal(data)
        status[round(t / PERIOD)] = v[0]

    lcm.Subscribe(CHANNELS["intent"], on_intent)
    lcm.Subscribe(CHANNELS["status"], on_status)
    count = int(seconds / PERIOD)
    start = time.perf_counter()
    for j in range(count):
        k = first_frame + j
        while (wait := start + j * PERIOD - time.perf_counter()) > 0:
            lcm.HandleSubscriptions(max(0, int(wait * 1000)))
        frame = frames[j % len(frames)]
        for s in STREAMS:
            lcm.Publish(CHANNELS[s], encode_signal(frame[s], k * PERIOD))
        sent[k] = time.perf_counter()
    end = time.perf_counter() + 2.0
    while time.perf_counter() < end and len(got) < count:
        lcm.HandleSubscriptions(20)
    lat = np.array([got[k] - sent[k] for k in sent if k in got]) * 1e3
    reaching = sum(1 for k in sent if status.get(k, 0.0) > 0.5)
    return lat, count - len(lat), reaching


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(SCENARIOS_DIR / "test_collab_6.yaml"))
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    serve = subprocess.Popen(
        [sys.executable, "-m", "diagrams.cli", "serve", args.scenario, "--lcm-url", URL],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert "listening" in serve.stdout.readline()
        lcm = DrakeLcm(URL)
        frames = reach_frames(scenario)
        lat, _, _ = measure(lcm, frames, 2.0, 0)  # warm-up
        rows = []
        lat, lost, reaching = measure(DrakeLcm(URL), frames, args.seconds, 1000)
        rows.append(("idle", lat, lost, reaching))
        spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            lat, lost, reaching = measure(DrakeLcm(URL), frames, args.seconds, 2000)
            rows.append(("one core busy", lat, lost, reaching))
        finally:
            spin.kill()
            spin.wait()
    finally:
        serve.send_signal(2)
        serve.communicate(timeout=30)
    print(f"hrc serve latency, frame in -> HRC_INTENT out ({args.seconds:g} s at 30 Hz each)")
    for name, lat, lost, reaching in rows:
        print(
            f"  {name:14s} median {np.median(lat):6.2f} ms  p99 {np.percentile(lat, 99):6.2f} ms"
            f"  max {lat.max():6.2f} ms  frames {len(lat)} (no reply {lost}, in a reach "
            f"{reaching})"
        )


if __name__ == "__main__":
    main()
