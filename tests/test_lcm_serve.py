"""``hrc serve``'s loop against faults: dropped, duplicated and reordered messages, a sensor
that pauses, a restart of the sender and of the service. Messages go through an in-memory LCM
(``memq://``): the same code path as UDP, with no network."""

import dataclasses as dc

import numpy as np
import pytest

from diagrams import layout
from diagrams.adapters import person_pose
from diagrams.human_side import home_hand_position
from diagrams.scenario import SCENARIOS_DIR, LcmConfig, load_scenario
from diagrams.serve import Service, sensor_frames
from systems.lcm_sensors import CHANNELS, STREAMS, decode_signal, encode_signal

PERIOD = 1 / 30


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIOS_DIR / "test_collab_6.yaml")


def frames(scenario, count=90):
    """A reach from the hand's home to cube 0 over 0.8 s after 0.5 s at rest."""
    n = scenario.scene.cube_count
    home = home_hand_position(scenario)
    x, y, _yaw = layout.cube_layout(scenario)[0]
    target = np.array([x, y, scenario.scene.cube_size / 2])
    out = []
    for k in range(count):
        s = np.clip((k * PERIOD - 0.5) / 0.8, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        objects = np.full(4 * n, np.nan)
        objects[:3] = target
        objects[3 * n] = 1.0
        out.append(
            {
                "hand": home + s * (np.asarray(target) - home),
                "gaze": np.full(6, np.nan),
                "torso": person_pose(scenario),
                "objects": objects,
            }
        )
    return out


class Feed:
    """Publishes frames into a service's own LCM and collects its replies."""

    def __init__(self, service):
        self.service, self.replies = service, []
        service.lcm.Subscribe(CHANNELS["intent"], lambda d: self.replies.append(decode_signal(d)))

    def send(self, k, frame, streams=STREAMS):
        for s in streams:
            self.service.lcm.Publish(CHANNELS[s], encode_signal(frame[s], k * PERIOD))
        self.pump()

    def pump(self):
        lcm = self.service.lcm
        while lcm.HandleSubscriptions(0) > 0:
            pass
        self.service.step()
        while lcm.HandleSubscriptions(0) > 0:
            pass


def test_serve_survives_faults_and_restarts(scenario):
    logged = []
    scenario = dc.replace(scenario, lcm=LcmConfig(url="memq://", stale_after=0.3))
    service = Service(scenario, log=logged.append)
    feed = Feed(service)
    data = frames(scenario)
    for k in range(45):  # session A, clean
        feed.send(k, data[k])
    clean = list(feed.replies)
    assert len(clean) == 45
    # faults: a duplicate, two frames swapped, a dropped hand message, the hand paused 0.5 s
    feed.send(45, data[45])
    feed.send(45, data[45], ("hand",))
    feed.send(47, data[47])
    feed.send(46, data[46])
    feed.send(48, data[48], ("gaze", "torso", "objects"))
    for k in range(49, 64):
        feed.send(k, data[k], ("gaze", "torso", "objects"))
    for k in range(64, 70):
        feed.send(k, data[k])
    c = service.inbox.counts
    # frame 46 came after 47 in every stream: ignored (4 out of order) and so missing from
    # each stream (4 dropped), with the hand's 48 to 63 (16 dropped)
    assert c.duplicates == 1 and c.out_of_order == 4 and c.dropped == 20 and c.restarts == 0
    stale_hand = {round(t / PERIOD): v[7] for t, v in feed.replies[45:]}
    assert len(stale_hand) == 25  # every frame answered, once
    # the hand's newest is frame 47: stale once older than 0.3 s (9 frames), until frame 64
    assert [k for k, v in stale_hand.items() if v] == list(range(57, 64))
    assert c.stale_frames == sum(stale_hand.values())
    assert all(np.isclose(v[:7].sum(), 1.0) for _, v in feed.replies)
    # the sender restarts: a new session from frame 0 repeats session A exactly
    before = len(feed.replies)
    for k in range(45):
        feed.send(k, data[k])
    assert service.inbox.counts.restarts == 1
    assert any("new session" in line for line in logged)
    again = feed.replies[before:]
    assert [t for t, _ in again] == [t for t, _ in clean]
    assert all(
        np.array_equal(a, b, equal_nan=True) for (_, a), (_, b) in zip(again, clean, strict=True)
    )
    # the service restarts: a new one joins the stream at frame 20 and answers from there
    fresh = Service(scenario, log=logged.append)
    late = Feed(fresh)
    for k in range(20, 45):
        late.send(k, data[k])
    assert [round(t / PERIOD) for t, _ in late.replies] == list(range(20, 45))
    assert fresh.inbox.counts.line().startswith("received 100, duplicates 0")


def test_sensor_frames_of_a_recording(scenario, tmp_path):
    reach = tmp_path / "reach.csv"
    reach.write_text("t,x,y,z\n0.0,0.1,0.2,0.3\n0.05,0.1,0.2,0.4\n0.1,0.1,0.2,0.5\n")
    cubes = tmp_path / "cubes.csv"
    cubes.write_text("name,x,y,z\na,0.0,0.1,0.02\nb,0.3,0.1,0.02\n")
    times, streams = sensor_frames(scenario, reach, cubes)
    assert np.allclose(times, [0.0, PERIOD, 2 * PERIOD, 3 * PERIOD])
    assert np.allclose(streams["hand"][1], [0.1, 0.2, 0.3 + 0.1 * PERIOD / 0.05])
    assert np.isnan(streams["gaze"]).all()
    n = scenario.scene.cube_count
    assert np.allclose(streams["objects"][0, 3:6], [0.3, 0.1, 0.02])
    assert np.isnan(streams["objects"][0, 6 : 3 * n]).all()
    assert streams["objects"][0, 3 * n : 3 * n + 3].tolist()[:2] == [1.0, 1.0]
    assert np.allclose(streams["torso"], person_pose(scenario))
