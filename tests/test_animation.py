"""reports.animation and plant.render: frames, files, sizes, interrupts, the command line."""
import math
import os
import stat

import numpy as np
import pytest
from PIL import Image

from analysis import simulate
from controllers import LQR, SwingUp
from plant import PAPER, CartPole
from plant.render import COLORS, CartPoleCanvas
from reports import animation
from reports.animation import GIF_BYTES_PER_PANEL_FRAME, animate, frame_times, render_frames
from reports.cli import main

PLANT = CartPole(PAPER)


@pytest.fixture(scope="module")
def runs():
    swing = simulate(PLANT, SwingUp(PLANT), [0, 0, math.pi, 0], 2.0)
    lqr = simulate(PLANT, LQR(PLANT), [0, 0, 0.5, 0], 2.0)
    return {"SwingUp": swing, "LQR": lqr}


def _gif_frames(path):
    im = Image.open(path)
    out, durations = [], []
    for i in range(im.n_frames):
        im.seek(i)
        durations.append(im.info.get("duration"))
        out.append(np.asarray(im.convert("RGB")))
    return out, durations


@pytest.mark.parametrize("duration,fps,speed,expect", [
    (8.0, 20, 1.0, 160), (2.0, 25, 0.5, 100), (3.0, 10, 2.0, 15), (0.05, 20, 1.0, 1)])
def test_frame_count_is_duration_times_fps_over_speed(duration, fps, speed, expect):
    t = frame_times(duration, fps, speed)
    assert t.size == expect
    assert np.allclose(np.diff(t), speed / fps) and t[0] == 0.0


def test_gif_frames_count_differ_and_stay_under_the_size_bound(runs, tmp_path):
    out = tmp_path / "two.gif"
    res = animate(runs, out, fps=10, speed=1.0)
    frames, durations = _gif_frames(out)
    assert res.frames == len(frames) == 20           # 2 s x 10 fps / 1
    assert set(durations) == {100}                   # ms per frame at 10 fps
    assert res.bytes == out.stat().st_size <= GIF_BYTES_PER_PANEL_FRAME * 2 * res.frames
    h = frames[0].shape[0]
    header = animation.HEADER
    for a, b in zip(frames, frames[1:]):
        # the pictures change, not only the time stamps (the swing-up moves all along)
        assert np.any(a[header:, :res.width // 2] != b[header:, :res.width // 2])
    assert frames[0].shape == (h, res.width, 3)
    # one fixed palette, mapped exactly: the background stays white, the cart its colour
    assert tuple(frames[0][header + 2, 2]) == (255, 255, 255)
    assert np.any(np.all(frames[-1] == COLORS["cart"], axis=2))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~_umask()


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_slow_motion_and_panels_side_by_side(runs):
    frames = list(render_frames(runs["LQR"], fps=20, speed=0.5, labels=["only"]))
    assert len(frames) == 80
    two = next(render_frames(runs, fps=20))
    assert two.shape[1] >= 2 * frames[0].shape[1]


def test_interrupt_leaves_no_partial_file(runs, tmp_path, monkeypatch):
    out = tmp_path / "anim.gif"
    out.write_bytes(b"old")
    calls = {"n": 0}
    real = CartPoleCanvas.draw

    def draw(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 9:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(CartPoleCanvas, "draw", draw)
    with pytest.raises(KeyboardInterrupt):
        animate(runs, out, fps=10)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim.gif"]


def test_unwritable_path_and_bad_arguments(runs, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError):
        animate(runs, blocker / "a.gif")
    for kwargs, word in (({"fps": 0}, "fps"), ({"speed": -1.0}, "speed"),
                         ({"fps": 500}, "fps"), ({"labels": ["one"]}, "labels")):
        with pytest.raises(ValueError, match=word):
            animate(runs, tmp_path / "a.gif", **kwargs)
    with pytest.raises(ValueError, match="out must end"):
        animate(runs, tmp_path / "a.png")
    with pytest.raises(TypeError, match="trajectories"):
        animate([], tmp_path / "a.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_mp4_needs_ffmpeg(runs, tmp_path, monkeypatch):
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match="ffmpeg"):
        animate(runs, tmp_path / "a.mp4")


def test_mp4_frames_are_piped_to_ffmpeg(runs, tmp_path, monkeypatch):
    """A stand-in ffmpeg that stores the raw frames it is sent: every frame arrives, whole,
    and the file is renamed into place."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\nfor last; do :; done\ncat > \"$last\"\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "a.mp4"
    res = animate(runs, out, fps=10)
    assert res.bytes == res.frames * res.width * res.height * 3 == out.stat().st_size
    assert res.width % 2 == 0 and res.height % 2 == 0


def test_canvas_geometry():
    c = CartPoleCanvas(200, 160, half_span=2.0, rod_length=1.0)
    k = min(200 / 4.0, 160 / 2.5)                     # pixels per metre
    assert c.pixels_per_metre == k
    up = c.draw([0, 0, 0, 0])
    assert tuple(up[int(80 - k), 100]) == COLORS["bob"]          # bob straight above
    left = c.draw([0, 0, math.pi / 2, 0])                         # theta > 0: bob at x - l
    assert tuple(left[80, int(100 - k)]) == COLORS["bob"]
    assert tuple(left[int(80 - k), 100]) == COLORS["background"]
    far = c.draw([10.0, 0, 0, 0], center=None)                    # the view follows the cart
    assert np.any(np.all(far == COLORS["cart"], axis=2))
    assert c.follow(0.5) == 0.0 and c.follow(10.0) == pytest.approx(10.0 - (2.0 - 1.0))
    with pytest.raises(ValueError, match="width"):
        CartPoleCanvas(8, 100)


def test_cli_animate_and_simulate_gif(tmp_path, capsys):
    out = tmp_path / "a.gif"
    rc = main(["animate", "--scenario", "paper", "--controllers", "LQR", "PID-RMSE",
               "--t-final", "1", "--fps", "10", "--out", str(out)])
    assert rc == 0 and Image.open(out).n_frames == 10
    gif = tmp_path / "s.gif"
    rc = main(["simulate", "--controller", "lqr", "--t-final", "0.5", "--gif", str(gif)])
    assert rc == 0 and Image.open(gif).n_frames == 10          # 0.5 s x 20 fps
    capsys.readouterr()
    for argv, word in (
            (["animate", "--scenario", "paper", "--controllers", "LQR", "--out",
              str(tmp_path / "file.gif" / "x.gif")], "--out"),
            (["animate", "--scenario", "nope", "--controllers", "LQR", "--out",
              str(tmp_path / "b.gif")], "--scenario"),
            (["animate", "--scenario", "paper", "--controllers", "LQRX", "--out",
              str(tmp_path / "b.gif")], "--controllers"),
            (["animate", "--scenario", "paper", "--controllers", "LQR", "--out",
              str(tmp_path / "b.png")], "--out"),
            (["animate", "--scenario", "paper", "--controllers", "LQR", "--fps", "0",
              "--out", str(tmp_path / "b.gif")], "--fps"),
            (["simulate", "--t-final", "0.1", "--gif", "/proc/x.gif"], "--gif"),
            (["simulate", "--t-final", "0.1", "--gif", str(tmp_path / "x.png")], "--gif")):
        (tmp_path / "file.gif").write_text("x")
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and word in err, err
    assert not (tmp_path / "b.gif").exists()


def test_the_committed_swing_up_gif_is_as_docs_animation_md_states_it():
    """The README's GIF, read with Pillow: the frames, the size, the rate and the file size
    that docs/animation.md states, and under the size bound of its panels and frames."""
    import re
    from pathlib import Path

    from reports.animation import GIF_BYTES_PER_PANEL_FRAME

    root = Path(__file__).resolve().parent.parent
    page = (root / "docs" / "animation.md").read_text()
    m = re.search(r"`reports/swingup.gif` is (\d+) frames of (\d+)x(\d+) at (\d+) fps, "
                  r"(\d+) kB", page)
    assert m, "docs/animation.md no longer states the GIF's frames and size"
    frames, width, height, fps, kb = map(int, m.groups())
    path = root / "reports" / "swingup.gif"
    with Image.open(path) as im:
        assert (im.n_frames, im.size) == (frames, (width, height))
        assert im.info["duration"] == 1000 // fps
    assert round(path.stat().st_size / 1000) == kb
    assert path.stat().st_size < GIF_BYTES_PER_PANEL_FRAME * 2 * frames
