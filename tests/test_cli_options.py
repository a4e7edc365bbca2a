"""``hrc``'s options as a new user meets them: defaults in every help, ``--version``, outputs
made before the run, summary.json before the replay, the progress bar, Drake's Meshcat line."""

import importlib.metadata
import json
from pathlib import Path

import pytest
import tqdm
from scripts import run_hrc

from diagrams import cli, collaboration
from diagrams.scenario import SCENARIOS_DIR, load_scenario


def _command_parsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return parser, sub.choices


def test_html_into_a_new_folder_writes_the_replay_and_the_summary_and_no_meshcat_line(tmp_path):
    html, out = tmp_path / "new" / "deeper" / "replay.html", tmp_path / "also" / "new"
    result = run_hrc(
        "simulate", "scenarios/test_small.yaml", "--html", str(html), "--out", str(out), "--quiet"
    )
    assert result.returncode == 0, result.stderr
    assert html.stat().st_size > 100_000
    assert json.loads((out / "summary.json").read_text())["sim_time"] == 2.0
    # Drake announces every Meshcat it makes; a replay serves nobody, so nothing is announced.
    assert "Meshcat listening" not in result.stdout + result.stderr
    assert "localhost" not in result.stdout + result.stderr


def test_meshcat_prints_its_url_once():
    result = run_hrc(
        "simulate", "scenarios/test_small.yaml", "--meshcat", "--duration", "0.3", "--quiet"
    )
    assert result.returncode == 0, result.stderr
    output = result.stdout + result.stderr
    assert output.count("http://localhost:") == 1 and "Meshcat: http://localhost:" in output


def test_summary_is_written_before_the_replay_and_survives_a_failed_replay(tmp_path, monkeypatch):
    class FailingHtml(type(Path())):
        def write_text(self, *args, **kwargs):
            if ".html" in self.name:
                raise OSError("No space left on device")
            return super().write_text(*args, **kwargs)

    monkeypatch.setattr(collaboration, "Path", FailingHtml)
    html, out = tmp_path / "replay.html", tmp_path / "run"
    argv = ["simulate", "scenarios/test_small.yaml", "--html", str(html), "--out", str(out)]
    with pytest.raises(OSError, match="No space"):
        cli.main([*argv, "--quiet"])
    assert json.loads((out / "summary.json").read_text())["method"] == "hold"
    assert not html.exists() and not list(tmp_path.glob(".replay.html.*"))


def test_before_replay_sees_the_result_before_the_replay_exists(tmp_path):
    scenario = load_scenario(SCENARIOS_DIR / "test_small.yaml")
    html = tmp_path / "r.html"
    seen = []

    def before(result):
        seen.append((result.sim_time, html.exists()))

    result = collaboration.simulate(scenario, 0.3, html=html, before_replay=before)
    assert seen == [(pytest.approx(0.3), False)]
    assert html.exists() and result.sim_time == pytest.approx(0.3)


def test_the_progress_bar_ends_where_the_task_ended(monkeypatch):
    bars = []

    class Recorded(tqdm.tqdm):
        def __init__(self, *args, **kwargs):
            kwargs["disable"] = False
            super().__init__(*args, **kwargs)
            bars.append(self)

        def close(self):
            self.closed_at = (self.n, self.total)
            super().close()

    monkeypatch.setattr(tqdm, "tqdm", Recorded)
    argv = ["simulate", "scenarios/test_solo_robot_6.yaml", "--set", "scene.cube_count=1"]
    assert cli.main(argv) == 0
    (bar,) = bars
    n, total = bar.closed_at
    # The scenario's cap is 40 s; the one-cube task ends near 3.9 s, and the bar with it.
    assert n == total
    assert 2.0 < total < 10.0


def test_version_is_the_installed_packages(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"hrc {importlib.metadata.version('hrc-intent')}"


def test_every_option_with_a_value_shows_its_default():
    parser, commands = _command_parsers()
    assert "``" not in parser.format_help() and "``" not in parser.description
    for name, command in commands.items():
        text = command.format_help()
        assert command.description, name
        for action in command._actions:
            if action.default is None or action.default is False or action.help is None:
                continue
            if action.option_strings and action.dest != "help" and action.nargs != 0:
                # The default's value or the help's own words about it.
                assert "default" in " ".join(action.help.split()) or (
                    f"(default: {action.default})" in " ".join(text.split())
                ), (name, action.dest)
    simulate = " ".join(commands["simulate"].format_help().split())
    assert "(default: the scenario's)" in simulate and "(default: none)" in simulate
    assert "(default: 10)" in " ".join(commands["experiment"].format_help().split())


@pytest.mark.parametrize(
    ("command", "expected"), [("experiment", "out/experiment"), ("evaluate-intent", "out/intent")]
)
def test_default_outputs_are_outside_the_committed_results(command, expected):
    args = cli.build_parser().parse_args([command])
    assert args.out == expected
    assert Path(args.out).parts[0] != "results"
