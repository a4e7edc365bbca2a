"""``hrc simulate --lcm`` and ``hrc serve`` as two processes on localhost against the in-process
Diagram, on a two-cube scene the robot and the person finish in under 5 s: the same per-cube
probabilities frame by frame, the same task events and the same T.

Skipped, saying why, where UDP multicast on localhost does not carry a message between two
processes (some sandboxes)."""

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import LeafSystem

from diagrams import methods
from diagrams.collaboration import simulate
from diagrams.scenario import SCENARIOS_DIR, load_scenario
from systems.lcm_sensors import CHANNELS, PUBLISH_OFFSET, decode_signal

DURATION = 10.0  # a timeout: the task ends before
# The service's replies equal the in-process estimator's outputs to this (float rounding of
# the same arithmetic); the closed loop sees them with no more than a frame's delay.
TOLERANCE = 1e-9


def _url(port: int) -> str:
    return f"udpm://239.255.76.67:{port}?ttl=0"


def multicast_works(url: str) -> str | None:
    """None when a message published by a child process arrives here; else why not."""
    try:
        lcm = DrakeLcm(url)
    except RuntimeError as e:
        return f"LCM cannot open {url}: {e}"
    got = []
    lcm.Subscribe("HRC_PROBE", got.append)
    code = (
        f"import time; from pydrake.lcm import DrakeLcm; lcm = DrakeLcm({url!r})\n"
        "for _ in range(20): lcm.Publish('HRC_PROBE', b'x'); time.sleep(0.05)"
    )
    child = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        lcm.HandleSubscriptions(50)
    child.wait()
    return None if got else f"no UDP multicast between processes on {url}"


class _Listener:
    """Collects a channel's ``lcmt_drake_signal`` rows (t, values...) on a thread."""

    def __init__(self, url, channel):
        self.rows, self._stop = [], threading.Event()
        self._lcm = DrakeLcm(url)
        self._lcm.Subscribe(channel, lambda d: self.rows.append(np.r_[decode_signal(d)]))
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            self._lcm.HandleSubscriptions(20)

    def stop(self):
        self._stop.set()
        self._thread.join()
        return np.array(self.rows)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    text = (SCENARIOS_DIR / "test_collab_6.yaml").read_text()
    path = tmp_path_factory.mktemp("lcm") / "intent2.yaml"
    text = text.replace("!TurnTaking {}", "!Intent {}").replace("cube_count: 6", "cube_count: 2")
    path.write_text(text)
    return path


def in_process(scenario):
    """The in-process run and its estimator's probabilities at every frame, read when the
    service publishes them (``PUBLISH_OFFSET`` after the frame)."""
    rows = []

    class Recorder(LeafSystem):
        def __init__(self, size, period):
            super().__init__()
            port = self.DeclareVectorInputPort("v", size)
            self.DeclarePeriodicPublishEvent(
                period,
                PUBLISH_OFFSET,
                lambda c: rows.append(np.r_[c.get_time(), port.Eval(c)]),
            )

    def build(builder, handles, scenario, perception, segmenter, supervisor):
        inference = methods.add_inference(
            builder, handles, scenario, perception, segmenter, supervisor
        )
        n = len(handles.cube_bodies) + 1
        recorder = builder.AddSystem(Recorder(n, 1 / scenario.estimator.observation_rate_hz))
        builder.Connect(
            inference.estimator.GetOutputPort("object_probabilities"),
            recorder.get_input_port(),
        )
        return inference

    result = simulate(scenario, DURATION, inference_builder=build)
    return result, np.array(rows)


def _hrc(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "diagrams.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kw,
    )


def test_simulate_over_lcm_matches_in_process(scene, tmp_path):
    url = _url(7761)
    why = multicast_works(url)
    if why is not None:
        pytest.skip(why)
    serve = _hrc("serve", str(scene), "--lcm-url", url, "--duration", "120")
    try:
        line = serve.stdout.readline()
        assert "listening" in line, line
        scenario = load_scenario(scene)
        result, reference = in_process(scenario)
        listener = _Listener(url, CHANNELS["intent"])
        sim = _hrc(
            "simulate", str(scene), "--lcm", "--lcm-url", url, "--duration", str(DURATION),
            "--quiet", "--out", str(tmp_path),
        )  # fmt: skip
        out, _ = sim.communicate(timeout=300)
        assert sim.returncode == 0, out
        time.sleep(0.5)
        replies = listener.stop()
    finally:
        serve.send_signal(2)
        log, _ = serve.communicate(timeout=60)
    n = 2
    assert "frames" in log and "restarts 0" in log, log
    assert result.success and len(reference) > 100
    frames = len(reference)
    assert len(replies) >= frames, (len(replies), log)
    replies = replies[:frames]
    assert np.allclose(replies[:, 0], reference[:, 0], atol=1e-6)
    diff = np.abs(replies[:, 1 : n + 2] - reference[:, 1:])
    assert diff.max() <= TOLERANCE, (diff.max(axis=1), np.argmax(diff.max(axis=1)))
    assert np.all(replies[:, n + 2 :] == 0.0)  # no stream was stale
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["phases"] == result.run_summary().phases
    assert summary["success"] and summary["T"] == result.run_summary().T
