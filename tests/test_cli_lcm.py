"""``hrc serve``, ``hrc replay-sensors`` and ``hrc simulate --lcm`` on the command line: bad
options are one line and exit 2; a replay publishes every frame."""

import pytest
from drake import lcmt_drake_signal

from diagrams import cli
from diagrams.scenario import SCENARIOS_DIR


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["serve", "scenarios/intent.yaml", "--stale-after", "0"], "--stale-after"),
        (["serve", "scenarios/intent.yaml", "--duration", "nan"], "--duration"),
        (["serve", "scenarios/intent.yaml", "--lcm-url", "udp://x"], "--lcm-url"),
        (["serve", "scenarios/intent.yaml", "--lcm-url", "udpm://1.2.3.4:70000"], "--lcm-url"),
        (["replay-sensors", "r.csv", "--objects", "c.csv", "--rate", "-1"], "--rate"),
        (["simulate", "scenarios/turn_taking.yaml", "--lcm"], "--lcm"),
        (["simulate", "scenarios/intent.yaml", "--lcm", "--reply-timeout", "0"], "--reply-timeout"),
    ],
)
def test_bad_options_are_one_line(argv, field, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"hrc: error: {field}"), err


def test_replay_sensors_publishes_every_frame(tmp_path, capsys, monkeypatch):
    reach = tmp_path / "reach.csv"
    reach.write_text("t,x,y,z\n" + "".join(f"{k / 30},0.1,0.2,0.3\n" for k in range(10)))
    cubes = tmp_path / "cubes.csv"
    cubes.write_text("name,x,y,z\na,0.0,0.1,0.02\n")
    sent = []

    class Recording:
        def __init__(self, url):
            assert url == "memq://"

        def Publish(self, channel, data):
            sent.append((channel, lcmt_drake_signal.decode(data)))

    monkeypatch.setattr("pydrake.lcm.DrakeLcm", Recording)
    argv = ["replay-sensors", str(reach), "--objects", str(cubes), "--rate", "100"]
    scenario = ["--scenario", str(SCENARIOS_DIR / "test_collab_6.yaml")]
    assert cli.main([*argv, *scenario, "--lcm-url", "memq://"]) == 0
    assert "replayed 10 frames" in capsys.readouterr().out
    assert len(sent) == 40
    assert [c for c, _ in sent[:4]] == ["HRC_HAND", "HRC_GAZE", "HRC_TORSO", "HRC_OBJECTS"]
    hand = [m for c, m in sent if c == "HRC_HAND"]
    assert [m.timestamp for m in hand] == [round(k / 30 * 1e6) for k in range(10)]
    assert list(hand[3].val) == pytest.approx([0.1, 0.2, 0.3])
    assert sent[3][1].coord[:3] == ["cube0_x", "cube0_y", "cube0_z"]
