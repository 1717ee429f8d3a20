"""Watching an episode: headless videos (evaluate --video, batch --video-dir/--video-rows), the
speed-fitted following view, and --gui through TraCI (the no-display error; the TraCI path
itself driven with the plain ``sumo`` binary, which needs no display)."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from signal_helpers import build_signal_net, crossing_env

from drl_safety import evaluate
from drl_safety.controllers import make_controller
from drl_safety.env.render import (
    SIGNAL_COLOURS,
    VIEW_MAX_M,
    VIEW_MIN_M,
    EpisodeRecorder,
    check_video_path,
    render_frame,
    view_extent,
)
from drl_safety.errors import ConfigError
from drl_safety.experiments import batch
from drl_safety.experiments.batch import VideoSpec, make_jobs
from drl_safety.experiments.runner import run_episode
from drl_safety.experiments.scenario import load_scenario
from drl_safety.world import gui
from drl_safety.world.sim import sumo_binary

REPO = Path(__file__).resolve().parents[1]


def test_view_extent_fits_the_speed() -> None:
    assert view_extent(0.0) == VIEW_MIN_M == 60.0
    assert view_extent(10.0) == pytest.approx(120.0)  # 60 + 6 * 10
    assert view_extent(-10.0) == pytest.approx(120.0)
    assert view_extent(200.0) == VIEW_MAX_M


def test_video_path_is_checked_before_running() -> None:
    assert check_video_path("a.GIF") == Path("a.GIF")
    with pytest.raises(ValueError, match=r"'\.avi'"):
        check_video_path("a.avi")


def colour_pixels(frame: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int(np.all(frame == np.array(rgb, np.uint8), axis=2).sum())


@pytest.fixture(scope="module")
def crossing(tmp_path_factory: pytest.TempPathFactory):
    return build_signal_net(tmp_path_factory.mktemp("watch_net"))


@pytest.mark.sumo
def test_frames_follow_the_ego_zoom_with_speed_and_show_the_signal(crossing, env_factory) -> None:
    env = crossing_env(env_factory, crossing, max_steps=400)
    rec = EpisodeRecorder()
    frames: dict[str, np.ndarray] = {}

    def capture() -> None:
        rec.capture(env)
        info = env.last_info
        if info.get("signal_state") == "red" and info["speed_mps"] < 0.05:
            frames.setdefault("waiting", render_frame(env))
        if info.get("step") == 5:
            frames["moving"] = render_frame(env)

    run_episode(env, make_controller("tracking"), seed=0, observer=capture)
    assert len(rec.frames) == 401  # the reset and every step
    waiting, moving = frames["waiting"], frames["moving"]
    assert waiting.shape == (400, 400, 3) and waiting.dtype == np.uint8
    # standing at the red stop line: the line is in view, drawn red, the view at its smallest
    assert colour_pixels(waiting, SIGNAL_COLOURS["red"]) > 10
    # the ego (blue) is near the image centre in both, bigger when the view is smaller
    ego_rgb = (40, 110, 255)
    assert colour_pixels(waiting, ego_rgb) > 2 * colour_pixels(moving, ego_rgb) > 0
    ys, xs = np.nonzero(np.all(waiting == np.array(ego_rgb, np.uint8), axis=2))
    assert abs(xs.mean() - 200) < 40 and abs(ys.mean() - 200) < 40


@pytest.mark.sumo
def test_evaluate_writes_a_gif_per_episode(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run.gif"
    args = ["--controller", "tracking", "--net", "straight_1lane", "--ego-speed", "10"]
    code = evaluate.main([*args, "--max-steps", "20", "--episodes", "2", "--video", str(out)])
    assert code == 0, capsys.readouterr().err
    for i in range(2):
        with Image.open(tmp_path / f"run_ep{i}.gif") as im:
            assert im.n_frames == 21 and im.size == (400, 400)
    assert "red_light_entries" in capsys.readouterr().out
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.sumo
def test_evaluate_writes_an_mp4(tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "run.mp4"
    args = ["--controller", "tracking", "--net", "straight_1lane", "--max-steps", "10"]
    assert evaluate.main([*args, "--video", str(out)]) == 0
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_evaluate_rejects_a_bad_video_name_before_running(tmp_path: Path, capsys) -> None:
    args = ["--controller", "tracking", "--net", "straight_1lane", "--video", "x.avi"]
    assert evaluate.main(args) == 2
    assert "unsupported video format '.avi'" in capsys.readouterr().err


def test_gui_without_a_display_says_what_to_do(monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(gui.sys, "platform", "linux")
    assert gui.display_problem() is not None
    args = ["--controller", "tracking", "--net", "straight_1lane", "--gui"]
    assert evaluate.main(args) == 2
    err = capsys.readouterr().err
    assert "--gui needs a display for sumo-gui" in err
    assert "DISPLAY" in err and "--video out.gif" in err and "xvfb-run" in err
    assert gui.display_problem({"DISPLAY": ":0"}) is None


@pytest.mark.sumo
def test_the_traci_path_drives_the_same_episode(crossing, env_factory) -> None:
    """What --gui runs, with the plain sumo binary (no window): the same record as libsumo."""

    def episode() -> dict:
        env = crossing_env(env_factory, crossing, max_steps=300)
        try:
            return run_episode(env, make_controller("tracking+shield"), seed=3)[0]
        finally:
            env.close()

    direct = episode()
    with gui.traci_backend(sumo_binary("sumo"), extra_args=[]) as api:
        via_traci = episode()
    from drl_safety.world import sim

    assert sim.libsumo is not api  # restored
    assert via_traci == direct


# ------------------------------------------------------------------------------ batch videos
SCENARIO = """
name = "tiny"
net = "straight_3lane"
ego_route = ["s0"]
duration_s = 2.0
seeds = 2

[ego]
lane = 1
speed_mps = 12.0
"""


@pytest.fixture()
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(SCENARIO)
    return path


def test_video_rows_parse_select_and_reject(scenario_file: Path, tmp_path: Path) -> None:
    spec = VideoSpec.parse(tmp_path, "scenario=tiny,seed=1; controller=apf")
    assert spec.selects("tiny", "tracking", 1) and spec.selects("other", "apf", 0)
    assert not spec.selects("tiny", "tracking", 0)
    assert VideoSpec.parse(tmp_path, "all").selects("x", "y", 7)
    for bad in ("seed", "colour=red", "seed="):
        with pytest.raises(ConfigError, match="--video-rows"):
            VideoSpec.parse(tmp_path, bad)
    with pytest.raises(ConfigError, match="selects no episode"):
        make_jobs([load_scenario(scenario_file)], ["tracking"], videos=spec)
    jobs = make_jobs(
        [load_scenario(scenario_file)], ["tracking"], videos=VideoSpec.parse(tmp_path, "seed=1")
    )
    assert [j.video_path for j in jobs] == [None, tmp_path / "tiny__tracking__1.gif"]


@pytest.mark.sumo
def test_batch_records_the_chosen_rows_and_reruns_a_missing_video(
    scenario_file: Path, tmp_path: Path
) -> None:
    out, videos = tmp_path / "r.csv", tmp_path / "v"
    args = [str(scenario_file), "--controllers", "tracking", "--workers", "1", "--out", str(out)]
    args += ["--no-progress", "--video-dir", str(videos), "--video-rows", "seed=1"]
    assert batch.main(args) == 0
    assert [p.name for p in videos.iterdir()] == ["tiny__tracking__1.gif"]
    with Image.open(videos / "tiny__tracking__1.gif") as im:
        assert im.n_frames == 21  # the reset and 20 steps
    with out.open(newline="") as fh:
        first = list(csv.DictReader(fh))
    (videos / "tiny__tracking__1.gif").unlink()
    assert batch.main(args) == 0  # only the row whose video is missing runs again
    assert (videos / "tiny__tracking__1.gif").is_file()
    with out.open(newline="") as fh:
        again = list(csv.DictReader(fh))
    drop = ("wall_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in again] == [
        {k: v for k, v in r.items() if k not in drop} for r in first
    ]


def test_batch_video_options_come_together(scenario_file: Path, tmp_path: Path, capsys) -> None:
    base = [str(scenario_file), "--out", str(tmp_path / "r.csv"), "--no-progress"]
    assert batch.main([*base, "--video-rows", "seed=0"]) == 2
    assert "needs --video-dir and --video-rows" in capsys.readouterr().err
    assert batch.main([*base, "--video-dir", str(tmp_path), "--video-rows", "seed=9"]) == 2
    assert "selects no episode" in capsys.readouterr().err


@pytest.mark.sumo
@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (apt install xvfb)")
def test_gui_under_a_virtual_display_runs_the_same_episode(tmp_path: Path) -> None:
    """The real sumo-gui through TraCI in Xvfb: the same episode row as the headless run."""
    args = ["--controller", "tracking+shield", "--net", "straight_1lane", "--ego-speed", "10"]
    args += ["--max-steps", "60"]
    headless, gui_csv = tmp_path / "headless.csv", tmp_path / "gui.csv"
    assert evaluate.main([*args, "--out", str(headless)]) == 0
    env = os.environ | {"PYTHONPATH": str(REPO)}
    env.pop("DISPLAY", None)
    cmd = ["xvfb-run", "-a", sys.executable, "-m", "drl_safety.evaluate", *args]
    cmd += ["--gui", "--gui-delay-ms", "0", "--out", str(gui_csv)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert gui_csv.read_text() == headless.read_text()
