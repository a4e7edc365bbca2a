"""Makes docs/replay.png, the README's picture of the intent replay: the intent scenario's first
seconds simulated into a Meshcat replay (as ``hrc simulate scenarios/intent.yaml --html``
writes it, legend included), opened in headless Chromium at a moment of the person's first
reach, and saved as a PNG.

    python docs/make_screenshot.py [--duration 4] [--at FRACTION] [--out docs/replay.png]

Needs Chromium (``apt-get install chromium``; or ``--browser PATH``). The replay's animation is
paused and sought to the moment shown (Meshcat's own ``animator.seek``), so the picture does not
depend on how fast the browser plays it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from diagrams.collaboration import simulate  # noqa: E402
from diagrams.scenario import SCENARIOS_DIR, load_scenario  # noqa: E402

# Pauses the replay at SECONDS once every command of the page has loaded (they load as fetches).
_SEEK = """<script>
setTimeout(function () {
  viewer.animator.pause();
  viewer.animator.seek(%(seconds).3f);
  viewer.set_dirty();
}, %(delay_ms)d);
</script>
"""


def first_reach_moment(phases: dict, fraction: float) -> float:
    """The time ``fraction`` of the way through the person's first reach."""
    reaches = [(s, e) for name, s, e, _cube in phases.get("human", []) if name == "reach"]
    if not reaches:
        raise SystemExit("no reach of the person in the simulated span: raise --duration")
    start, end = reaches[0]
    return start + fraction * (end - start)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--scenario", default=str(SCENARIOS_DIR / "intent.yaml"))
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    parser.add_argument(
        "--at", type=float, default=0.35, help="fraction of the person's first reach shown"
    )
    parser.add_argument("--out", default=str(REPO / "docs" / "replay.png"))
    parser.add_argument("--size", default="1280,800", help="window width,height in pixels")
    parser.add_argument("--browser", default=None, help="Chromium (default: found on PATH)")
    parser.add_argument("--keep-html", default=None, help="also keep the replay here")
    args = parser.parse_args()
    browser = args.browser or next(
        (b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None
    )
    if browser is None:
        raise SystemExit("no Chromium found (apt-get install chromium, or --browser PATH)")

    scenario = load_scenario(args.scenario, estimator=True)
    with tempfile.TemporaryDirectory() as tmp:
        replay = Path(tmp) / "replay.html"
        result = simulate(scenario, args.duration, html=replay)
        seconds = first_reach_moment(result.log.phases, args.at)
        text = replay.read_text()
        if args.keep_html:
            Path(args.keep_html).write_text(text)
        at = text.rfind("</body>")
        page = Path(tmp) / "shot.html"
        page.write_text(text[:at] + _SEEK % {"seconds": seconds, "delay_ms": 4000} + text[at:])
        out = Path(args.out).resolve()
        out.parent.mkdir(parents=True, exist_ok=True)
        command = [
            browser,
            "--headless=new",
            "--no-sandbox",  # as root in a container
            "--use-angle=swiftshader",  # WebGL without a GPU
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            f"--window-size={args.size}",
            "--virtual-time-budget=8000",
            f"--screenshot={out}",
            page.as_uri(),
        ]
        done = subprocess.run(command, capture_output=True, text=True, timeout=300)
        if done.returncode != 0 or not out.exists():
            sys.stderr.write(done.stderr)
            raise SystemExit(f"{browser} failed (exit {done.returncode})")
    print(
        f"t = {seconds:.2f} s of the replay (the person's first reach, {args.at:.0%}); wrote {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
