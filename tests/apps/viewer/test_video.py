"""Videos decoded again: frame count, size, the wheel drawn where the data puts it."""

from __future__ import annotations

import numpy as np
import pytest

from torus_fmu.apps.cli import main as cli
from torus_fmu.apps.viewer.data import frame_times, load_run
from torus_fmu.apps.viewer.mesh import TIRE_DARK, TIRE_LIGHT
from torus_fmu.apps.viewer.video import Options, Renderer, render_video


def _decode(path):
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = gen.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    return meta, frames


def _tire_pixels(frame: np.ndarray, width: int, height: int) -> np.ndarray:
    """(row, col) of pixels in the tire's shaded colours (bluish grey), outside the
    corner panels (clock, inset map, legend)."""
    f = frame.astype(int)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    ok = (b - r >= 6) & (b - r <= 45) & (g - r <= 22) & (b < 215) & (g - r >= 0)
    ok[: int(0.2 * height), : int(0.25 * width)] = False   # clock
    ok[: int(0.4 * height), int(0.68 * width):] = False    # inset map
    ok[int(0.7 * height):, : int(0.25 * width)] = False    # legend
    return np.argwhere(ok)


def test_mp4_frames_and_wheel_follows_the_track(straight_csv, tmp_path):
    run = load_run(straight_csv)
    opts = Options(fps=10.0, width=480, height=270, camera="fixed")
    info = render_video(run, tmp_path / "straight.mp4", opts, workers=1)
    meta, frames = _decode(info["path"])
    times = frame_times(run.t[0], run.t[-1], 10.0, 1.0)
    assert len(frames) == len(times) == info["frames"] == 21
    assert meta["size"] == (480, 270) and frames[0].shape == (270, 480, 3)
    # where the wheel is drawn (centroid of tire-coloured pixels) against where the data
    # says its centre is (projected by the fixed camera): the wheel moves 6 m, the drawn
    # position follows it frame by frame
    r = Renderer(run, opts)
    pose = run.at(times)
    drawn, want = [], []
    for i, frame in enumerate(frames):
        px = _tire_pixels(frame, 480, 270)
        assert len(px) > 30, f"no wheel found in frame {i}"
        drawn.append([px[:, 1].mean(), 270 - px[:, 0].mean()])
        sc = r.scene({k: pose[k][i] for k in pose})
        sx, sy, _ = r.camera_at(sc["centre"]).project(sc["centre"])
        want.append([sx, sy])
    drawn, want = np.array(drawn), np.array(want)
    travel = np.linalg.norm(want[-1] - want[0])
    assert travel > 100  # pixels: the run crosses the picture
    err = np.linalg.norm(drawn - want, axis=1)
    assert err.max() < 0.08 * travel, (err.max(), travel)
    # and it moves the way the data moves, in order
    step_d, step_w = np.diff(drawn, axis=0), np.diff(want, axis=0)
    cos = np.sum(step_d * step_w, axis=1) / (np.linalg.norm(step_d, axis=1)
                                              * np.linalg.norm(step_w, axis=1))
    assert np.median(cos) > 0.9


def test_tire_colours_are_what_the_detector_looks_for():
    for rgb in (TIRE_LIGHT, TIRE_DARK):
        px = (np.array(rgb) * 0.9 * 255).astype(np.uint8)[None, None, :]
        assert len(_tire_pixels(np.tile(px, (300, 300, 1)), 300, 300)) > 0


def test_animate_command_mp4_beside_csv_and_gif(turn_csv, tmp_path, capsys):
    import shutil

    csv = tmp_path / "turn.csv"
    shutil.copy(turn_csv, csv)
    assert cli.main(["animate", str(csv), "--fps", "10", "--size", "320x180", "--forces",
                     "--end", "1.0"]) == 0
    mp4 = tmp_path / "turn.mp4"
    assert capsys.readouterr().out.strip() == str(mp4)
    meta, frames = _decode(mp4)
    assert len(frames) == 11 and meta["size"] == (320, 180)
    gif = tmp_path / "out" / "turn.gif"
    assert cli.main(["animate", str(csv), "--gif", "--out", str(gif), "--fps", "5",
                     "--speed", "2", "--camera", "fixed", "--hold", "1"]) == 0
    import imageio.v3 as iio

    frames = iio.imread(gif, index=None)
    # 3 s at 2x real time, 5 frames/s: 8 frames, then 1 s (5 frames) held
    assert frames.shape[0] == 8 + 5 and frames.shape[1:3] == (270, 480)
    err = capsys.readouterr().err
    assert "rendering" in err and "wrote" in err


def test_forces_need_their_columns(straight_csv, tmp_path, capsys):
    csv = tmp_path / "few.csv"
    head, *rows = straight_csv.read_text().splitlines()
    names = [n.strip('"') for n in head.split(",")]
    keep = [i for i, n in enumerate(names) if not n.startswith("F_")]
    csv.write_text("\n".join(",".join(line.split(",")[i] for i in keep)
                             for line in [head] + rows) + "\n")
    assert cli.main(["animate", str(csv), "--forces"]) == 2
    assert "--forces needs the columns F_long, F_lat, F_normal" in capsys.readouterr().err


@pytest.mark.parametrize("workers", [2])
def test_parallel_drawing_gives_the_same_frames(turn_csv, tmp_path, workers):
    run = load_run(turn_csv)
    opts = Options(fps=10.0, width=320, height=180, t_end=2.9)
    a = render_video(run, tmp_path / "a.mp4", opts, workers=1)
    b = render_video(run, tmp_path / "b.mp4", opts, workers=workers)
    fa, fb = _decode(a["path"])[1], _decode(b["path"])[1]
    assert len(fa) == len(fb) == 30
    assert max(np.abs(x.astype(int) - y.astype(int)).mean() for x, y in zip(fa, fb)) < 0.5


def test_frames_announced_are_the_frames_written_and_ffmpeg_is_quiet(turn_csv, tmp_path,
                                                                      capfd):
    """``--end`` and ``--hold`` are in the announced count (it said 526 for 46 before), and
    ffmpeg's own notes (the GIF palette filter's) do not reach the terminal (fd level)."""
    import re
    import shutil

    import imageio.v3 as iio

    csv = tmp_path / "turn.csv"
    shutil.copy(turn_csv, csv)
    assert cli.main(["animate", str(csv), "--gif", "--end", "1", "--hold", "0.4",
                     "--fps", "10", "--size", "160x90", "--camera", "fixed"]) == 0
    err = capfd.readouterr().err
    announced = int(re.search(r"rendering .*?: (\d+) frames at", err).group(1))
    wrote = int(re.search(r"wrote .*?: (\d+) frames", err).group(1))
    frames = iio.imread(tmp_path / "turn.gif", index=None)
    assert announced == wrote == frames.shape[0] == 11 + 4
    ours = ("rendering ", "  frame ", "wrote ")
    assert [ln for ln in err.splitlines() if not ln.startswith(ours)] == [], err


def test_param_overrides_the_wheel_and_refuses_a_unit(straight_csv, tmp_path, capsys):
    """``--param r=0.25`` reaches the drawn wheel (it passed the parsed tuples on before);
    a unit on it is refused in one line."""
    from torus_fmu.apps.viewer.data import load_run

    out = tmp_path / "p.gif"
    assert cli.main(["animate", str(straight_csv), "--gif", "--end", "0.2", "--size",
                     "160x90", "--param", "r=0.25", "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    assert load_run(straight_csv, params={"r": 0.25}).params["r"] == 0.25
    assert cli.main(["animate", str(straight_csv), "--param", "r=0.25m"]) == 2
    assert "give the wheel parameter as a plain number" in capsys.readouterr().err
