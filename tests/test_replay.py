"""desim replay (analysis/replay.py, analysis/replay_draw.py, docs/replay.md): frame selection, what each frame shows, the
GIF and HTML outputs, the one-line errors, and the HTML player in a real headless Chromium."""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import replay as rp
from analysis import replay_draw
from analysis.replay_draw import Painter
from desim.cli import main
from desim.errors import DesimError
from desim.record.results import RunResult

# Two stages of 4 packets over 15 m (done by step ~16), the jammer off in the first and on in
# the second, the sink moving 5 m in the second; 600 steps with early stop off, so the replay
# has a stage change, a moving node and a long tail. Runs in about 2 s.
TWO_STAGES = """\
name: two-stage
steps: 600
arena: {width: 60, height: 40}
swarm: {size: 3, start: {center: [12, 20], radius: 2}}
nodes:
  - {id: source, position: [10, 20]}
  - {id: sink, position: [25, 20]}
jammers:
  - {id: j1, position: [50, 32], power_dbm: -20}
stages:
  - packets: 4
    traffic: {source: {out: 100}, sink: {in: 100}}
  - packets: 4
    traffic: {source: {out: 100}, sink: {in: 100}}
    jammers_active: [j1]
    waypoints: {sink: [[30, 20]]}
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("replay")
    (base / "two.yaml").write_text(TWO_STAGES)
    assert main(["run", str(base / "two.yaml"), "--controller", "mb1", "--out", str(base / "out"),
                 "--no-progress", "--no-early-stop"]) == 0
    (d,) = (base / "out").iterdir()
    return d


@pytest.fixture(scope="module")
def run(run_dir):
    return rp.load_run(run_dir)


def _gif_frames(path: Path) -> list[np.ndarray]:
    from PIL import Image

    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
        return out


# ------------------------------------------------------------------------------ frame steps


def test_every_start_and_end_select_the_steps(run) -> None:
    assert rp.frame_steps(run, every=100) == [0, 100, 200, 300, 400, 500, 599]
    assert rp.frame_steps(run, every=100, start=50, end=250) == [50, 150, 250]
    assert rp.frame_steps(run, every=100, start=50, end=260) == [50, 150, 250, 260]
    assert rp.frame_steps(run, every=1, start=10, end=13) == [10, 11, 12, 13]
    auto = rp.frame_steps(run)
    assert auto[0] == 0 and auto[-1] == 599 and len(auto) <= rp.AUTO_FRAMES
    gaps = set(np.diff(auto[:-1]).tolist())
    assert len(gaps) == 1 and gaps.pop() >= 599 / rp.AUTO_FRAMES


# ----------------------------------------------------------------------------- what to draw


def test_frames_follow_the_traces(run) -> None:
    steps = rp.frame_steps(run, every=50)
    frames = rp.frames(run, steps)
    assert [f.step for f in frames] == steps
    st = run.traces["steps"].set_index("step")
    agents = run.traces["agents"]
    packets = run.traces["packets"]
    graphs = run.link_graphs(steps)
    for f in frames:
        assert f.stage == st.loc[f.step, "stage"] and f.stages == 2
        assert f.delivered == st.loc[f.step, "delivered"]
        data = packets[packets["kind"].astype(str) == "data"]
        assert f.acknowledged == int((data["acknowledged"].dropna() <= f.step).sum())
        at = agents[agents["step"] == f.step].sort_values("agent")
        np.testing.assert_allclose(f.positions, at[["x", "y"]].to_numpy(float))
        assert f.behaviours.tolist() == at["behaviour"].tolist()
        assert set(f.links) == {tuple(sorted(e)) for e in graphs[f.step].edges()}
        assert f.seconds == pytest.approx(f.step * 0.1)
    assert {f.stage for f in frames} == {0, 1}
    # The sink moves from (25, 20) to (30, 20) in the second stage; the source stays.
    assert frames[0].nodes == {"source": (10.0, 20.0), "sink": (25.0, 20.0)}
    assert frames[-1].nodes["sink"] == pytest.approx((30.0, 20.0), abs=1e-3)
    assert frames[-1].delivered == 8 and frames[-1].acknowledged == 8 and frames[-1].packets == 8
    assert frames[0].links, "agents start next to each other: some link is usable at step 0"


def test_jammer_shading_follows_jammers_active(run) -> None:
    frames = rp.frames(run, rp.frame_steps(run, every=50))
    assert {(f.stage, f.jammers_active) for f in frames} == {(0, ()), (1, ("j1",))}
    from matplotlib.patches import Polygon

    painter = Painter(run)

    def shaded_zones() -> int:
        zones = [p for p in painter.ax.patches if isinstance(p, Polygon)]
        assert zones, "the jammer's zone is drawn in every stage"
        return sum(p.get_facecolor()[3] > 0 for p in zones)

    painter.paint(frames[0])
    assert shaded_zones() == 0
    painter.paint(frames[-1])
    assert shaded_zones() > 0


def test_frames_hold_the_last_record_of_a_sparse_trace(run) -> None:
    # As with --trace-every 10: agents recorded every 10 steps; a frame between two records
    # shows the earlier one.
    sparse = RunResult(run.summary, {**run.traces,
                                        "agents": run.traces["agents"].query("step % 10 == 0")},
                          run.scenario)
    (f,) = rp.frames(sparse, [37])
    (g,) = rp.frames(run, [30])
    np.testing.assert_array_equal(f.positions, g.positions)


# ----------------------------------------------------------------------------------- outputs


def test_gif_has_one_frame_per_step_drawn(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "run.gif"
    assert main(["replay", str(run_dir), "--every", "100", "--start", "50", "--out", str(out)]) == 0
    # steps 50, 150, ..., 550 and the last, 599
    assert "7 frames of steps 50..599" in capsys.readouterr().out
    frames = _gif_frames(out)
    assert len(frames) == 7
    assert not np.array_equal(frames[0], frames[-1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]   # no temporaries left


def test_html_is_self_contained(run_dir, tmp_path) -> None:
    out = tmp_path / "run.html"
    assert main(["replay", str(run_dir), "--every", "200", "--out", str(out)]) == 0
    page = out.read_text()
    assert 'data-frames="4"' in page
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert "<link" not in page and "@import" not in page
    assert len(re.findall(r'"iVBORw0KGgo', page)) == 4   # four inline PNGs


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_with_ffmpeg(run_dir, tmp_path) -> None:
    out = tmp_path / "run.mp4"
    assert main(["replay", str(run_dir), "--every", "200", "--out", str(out)]) == 0
    assert out.read_bytes()[4:8] == b"ftyp"


def test_mp4_without_ffmpeg_says_so(run_dir, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    out = tmp_path / "run.mp4"
    assert main(["replay", str(run_dir), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"--out: {out}: ffmpeg not found; use .gif or .html\n"
    assert not out.exists()


def test_ffmpeg_failing_is_one_line(run_dir, tmp_path, capsys, monkeypatch) -> None:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "ffmpeg"
    fake.write_text("#!/bin/sh\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:/usr/bin:/bin")
    out = tmp_path / "run.mp4"
    assert main(["replay", str(run_dir), "--every", "200", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"--out: {out}: ffmpeg failed") and err.count("\n") == 1, err
    assert not out.exists()


def test_a_failed_render_leaves_the_old_file(run_dir, tmp_path, monkeypatch) -> None:
    out = tmp_path / "run.gif"
    out.write_bytes(b"old")
    painted = []

    def paint(self, frame):
        painted.append(frame.step)
        if len(painted) == 2:
            raise RuntimeError("disk gone")

    monkeypatch.setattr(Painter, "paint", paint)
    with pytest.raises(RuntimeError):
        main(["replay", str(run_dir), "--every", "100", "--out", str(out)])
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]


# ------------------------------------------------------------------------------------ errors


def _damaged(run_dir: Path, tmp_path: Path, how: str) -> Path:
    d = tmp_path / "damaged"
    shutil.copytree(run_dir, d)
    if how == "truncated":
        data = (d / "agents.parquet").read_bytes()
        (d / "agents.parquet").write_bytes(data[: len(data) // 2])
    elif how == "missing":
        (d / "edges.parquet").unlink()
    elif how == "column":
        pd.read_parquet(d / "steps.parquet").drop(columns="delivered").to_parquet(d / "steps.parquet")
    elif how == "failed":
        for p in d.iterdir():
            p.unlink()
        (d / "error.json").write_text('{"error": "ValueError: boom"}')
    return d


@pytest.mark.parametrize("args, starts", [
    (["--every", "0"], "--every: 0 must be >= 1"),
    (["--start", "600"], "--start: 600 is outside the run (steps 0..599)"),
    (["--end", "-1"], "--end: -1 is outside the run"),
    (["--start", "300", "--end", "200"], "--start: 300 must be below --end 200"),
    (["--start", "300", "--end", "300"], "--start: 300 must be below --end 300"),
    (["--out", "{tmp}/run.png"], "--out: {tmp}/run.png: replay writes .gif, .mp4 or .html"),
    (["--out", "{tmp}/afile/run.gif"], "--out: {tmp}/afile: exists and is not a directory"),
    (["--out", "{tmp}/empty.gif"], "--out: {tmp}/empty.gif: is a directory, not a file"),
    (["--dir", "{tmp}/nowhere"], "{tmp}/nowhere: no such directory"),
    (["--dir", "{tmp}/empty"], "{tmp}/empty: not a complete run directory (no summary.json"),
    (["--damage", "truncated"], "{tmp}/damaged: damaged run directory ("),
    (["--damage", "missing"], "{tmp}/damaged: not a complete run directory (no edges.parquet)"),
    (["--damage", "column"], "{tmp}/damaged: damaged run directory (steps.parquet has no column delivered)"),
    (["--damage", "failed"], "{tmp}/damaged: a failed run (error.json): ValueError: boom"),
])
def test_bad_input_is_one_line_and_exit_2_before_drawing(run_dir, tmp_path, capsys, monkeypatch,
                                                         args, starts) -> None:
    (tmp_path / "afile").write_text("")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty.gif").mkdir()
    monkeypatch.setattr(replay_draw, "write_replay", lambda *a, **k: pytest.fail("drew before checking"))
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    directory, out = str(run_dir), str(tmp_path / "run.gif")
    if "--dir" in args:
        directory = args.pop(args.index("--dir") + 1)
        args.remove("--dir")
    if "--damage" in args:
        directory = str(_damaged(run_dir, tmp_path, args.pop(args.index("--damage") + 1)))
        args.remove("--damage")
    if "--out" in args:
        out = args.pop(args.index("--out") + 1)
        args.remove("--out")
    assert main(["replay", directory, "--out", out, *args]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err.startswith(starts.replace("{tmp}", str(tmp_path))), captured.err
    assert not Path(out).is_file()


def test_too_many_frames_is_refused_with_the_every_that_fits(run_dir, tmp_path, capsys,
                                                             monkeypatch) -> None:
    monkeypatch.setattr(rp, "MAX_FRAMES", 100)
    assert main(["replay", str(run_dir), "--every", "2", "--out", str(tmp_path / "r.gif")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("--every: 2 gives 301 frames for steps 0..599; at most 100 (use --every 7 ")
    # 7 is the least that fits: 0, 7, ..., 595 and 599 are 87 frames; 6 would make 101.
    assert len(rp.frame_steps(rp.load_run(run_dir), every=7)) == 87
    with pytest.raises(DesimError, match="--every: 6 gives 101 frames"):
        rp.frame_steps(rp.load_run(run_dir), every=6)


# ------------------------------------------------------------------------- in a real browser


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None,
                    reason="chromium is not installed (apt-get install chromium chromium-driver; "
                           ".ci/run does)")
def test_html_player_in_headless_chromium(run_dir, tmp_path) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    driver_path = shutil.which("chromedriver")
    assert driver_path, "chromium is installed but chromedriver is not (apt-get install chromium-driver)"
    out = tmp_path / "run.html"
    assert main(["replay", str(run_dir), "--every", "100", "--out", str(out)]) == 0
    n = len(rp.frame_steps(rp.load_run(run_dir), every=100))

    options = webdriver.ChromeOptions()
    options.binary_location = _chromium()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=900,900"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        driver.get(out.as_uri())
        js = driver.execute_script

        def wait(condition: str, seconds: float = 10) -> None:
            deadline = time.monotonic() + seconds
            while not js(f"return {condition};"):
                assert time.monotonic() < deadline, f"timed out waiting for {condition}"
                time.sleep(0.05)

        root = "document.getElementById('replay')"
        wait(f"{root}.dataset.ready === '1'")
        assert js(f"return {root}.dataset.frames;") == str(n)
        slider = driver.find_element("id", "replay-slider")
        assert slider.get_attribute("max") == str(n - 1)
        label = driver.find_element("id", "replay-label")
        assert re.fullmatch(rf"frame 1/{n}\s+step 0", label.text), label.text
        canvas = "document.getElementById('replay-canvas').toDataURL()"
        blank = js("var c = document.createElement('canvas'); var r = "
                   "document.getElementById('replay-canvas'); c.width = r.width; "
                   "c.height = r.height; return c.toDataURL();")
        first = js(f"return {canvas};")
        assert first != blank, "frame 0 was drawn on the canvas"

        # The slider to the last frame, as a user drags it (an input event).
        js("var s = document.getElementById('replay-slider'); s.value = s.max; "
           "s.dispatchEvent(new Event('input', {bubbles: true}));")
        wait(f"{root}.dataset.frame === '{n - 1}'")
        assert f"{n}/{n}" in label.text and "step 599" in label.text
        last = js(f"return {canvas};")
        assert last != first

        # Play from the start moves the slider by itself; pause stops it.
        js("document.getElementById('replay-slider').value = 0; document.getElementById("
           "'replay-slider').dispatchEvent(new Event('input'));")
        driver.find_element("id", "replay-play").click()
        wait("+document.getElementById('replay-slider').value >= 2", seconds=5)
        driver.find_element("id", "replay-play").click()
        held = slider.get_attribute("value")
        time.sleep(0.3)
        assert slider.get_attribute("value") == held
        assert driver.find_element("id", "replay-play").text == "Play"
    finally:
        driver.quit()


def test_replay_has_help_for_every_option_and_an_example() -> None:
    # The check tests/test_shipped.py makes of every other subcommand.
    from test_shipped import (
        test_every_option_has_help_and_the_help_ends_with_an_example as check,
    )

    check("replay")
