"""Stroboscopic figures, matplotlib and MuJoCo frames, GIF/MP4 writing."""

import dataclasses
import importlib.util

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from dmfftc import animation, render
from dmfftc.animation import (
    draw_frames,
    frame_indices,
    plot_stroboscopic,
    run_robot,
    save_video,
)
from dmfftc.errors import BackendNotInstalledError, ConfigError
from dmfftc.plant.mjcf import dm_control_jaco_robot
from dmfftc.render import render_frames
from dmfftc.scenario import get_scenario
from dmfftc.scenario.config import PlantConfig
from dmfftc.simulation import simulate

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
HAS_DM_CONTROL = importlib.util.find_spec("dm_control") is not None


@pytest.fixture(scope="module")
def kin_run():
    """paper-B (θ3 locked) for 1 s on the kinematic plant."""
    return simulate(get_scenario("paper-B").with_overrides(duration=1.0))


@pytest.fixture(scope="module")
def jaco_run():
    """Sec. VII-A with θ3 locked, 0.2 s on dm-control's Jaco."""
    if not (HAS_MUJOCO and HAS_DM_CONTROL):
        pytest.skip("needs mujoco and dm-control (dmfftc[mujoco])")
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # e.g. MUJOCO_GL=osmesa without libOSMesa
        pytest.skip(f"mujoco does not import here: {exc!r}")
    from dmfftc.scenario.experiments import paper_exp_drawing_3

    return simulate(paper_exp_drawing_3().with_overrides(duration=0.2))


@pytest.fixture(scope="module")
def gl():
    if not HAS_MUJOCO:
        pytest.skip("needs mujoco")
    name = render.gl_backend()
    if name is None:
        pytest.skip(f"no OpenGL backend for offscreen MuJoCo rendering: {animation.GL_HINT}")
    return name


def test_frame_indices():
    t = np.arange(1001) * 1e-3
    assert frame_indices(t, 0.25).tolist() == [0, 250, 500, 750, 1000]
    assert frame_indices(t, 0.3).tolist() == [0, 300, 600, 900]
    assert len(frame_indices(t, 1e-4)) == 1001  # at most one per sample
    with pytest.raises(ConfigError, match="every"):
        frame_indices(t, 0.0)


def test_stroboscopic_draws_the_sampled_poses_and_the_locked_joint(kin_run):
    fig = plot_stroboscopic(kin_run, every=0.25)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert ax.name == "3d"
    fig.canvas.draw()  # projects the 3-D segments
    (arm,) = [c for c in ax.collections if c.get_gid() == "arm-poses"]
    n = kin_run.config.robot.n
    assert len(arm.get_segments()) == 5 * n  # t = 0, 0.25, 0.5, 0.75, 1 s
    (lock,) = [ln for ln in ax.lines if ln.get_gid() == "locked-3"]
    xs, ys, zs = lock.get_data_3d()
    assert len(xs) == 5
    # the marker sits on joint 3, the origin of DH frame 2
    expected = kin_run.config.robot.joint_positions(kin_run.theta[0])[2]
    np.testing.assert_allclose([xs[0], ys[0], zs[0]], expected, atol=1e-12)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "θ3 locked" in labels and "desired $r_d$" in labels
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])  # equal aspect
    assert not [ln for ln in ax.lines if (ln.get_gid() or "").startswith("locked-5")]


def test_run_robot_uses_the_dm_control_table_for_the_jaco(kin_run):
    assert run_robot(kin_run) is kin_run.config.robot
    cfg = dataclasses.replace(
        kin_run.config, plant=PlantConfig(kind="mujoco", model="dm-control-jaco", tool_length=0.1)
    )
    assert run_robot(dataclasses.replace(kin_run, config=cfg)) == dm_control_jaco_robot(0.1)


def test_draw_frames_gives_rgb_frames(kin_run):
    frames = list(draw_frames(kin_run, width=160, height=120, every=0.5))
    assert len(frames) == 3
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # the caption's time changes


def test_mp4_without_imageio_ffmpeg_fails_before_writing(kin_run, tmp_path, monkeypatch):
    monkeypatch.setattr(animation, "ffmpeg_executable", lambda: None)
    with pytest.raises(BackendNotInstalledError, match=r"imageio-ffmpeg: pip install"):
        save_video(kin_run, tmp_path / "run.mp4", fps=10, every=0.1, width=160, height=120)
    assert list(tmp_path.iterdir()) == []  # no GIF instead, no partial file


def test_gif_writes_every_frame(kin_run, tmp_path):
    out = save_video(kin_run, tmp_path / "run.gif", fps=10, every=0.1, width=160, height=120)
    assert out == tmp_path / "run.gif"
    assert out.read_bytes()[:4] == b"GIF8"
    with Image.open(out) as im:
        assert im.n_frames == 11 and im.size == (160, 120)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]  # no partial file


@pytest.mark.skipif(animation.ffmpeg_executable() is None, reason="needs imageio-ffmpeg")
def test_mp4_is_written_through_imageio(kin_run, tmp_path, recwarn):
    import imageio.v2 as iio

    out = save_video(kin_run, tmp_path / "run.mp4", fps=10, every=0.5, width=161, height=121)
    assert out == tmp_path / "run.mp4"
    with iio.get_reader(out, format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == 3  # t = 0, 0.5, 1 s
    assert frames[0].shape == (122, 162, 3)  # padded to even sizes for yuv420p, not rescaled
    assert not [w for w in recwarn if issubclass(w.category, UserWarning)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4"]


def test_bad_video_requests(kin_run, tmp_path):
    with pytest.raises(ConfigError, match=r"\.mp4 or \.gif"):
        save_video(kin_run, tmp_path / "run.avi")
    with pytest.raises(ConfigError, match="width"):
        save_video(kin_run, tmp_path / "run.gif", width=4)
    with pytest.raises(ConfigError, match="MuJoCo run"):
        render_frames(kin_run)


def test_without_gl_mujoco_rendering_says_how_to_enable_it(kin_run, tmp_path, monkeypatch):
    monkeypatch.setattr(render, "gl_backend", lambda: None)
    cfg = dataclasses.replace(kin_run.config, plant=PlantConfig(kind="mujoco"))
    fake_mujoco_run = dataclasses.replace(kin_run, config=cfg)
    match = "MUJOCO_GL=egl" if HAS_MUJOCO else "mujoco"
    with pytest.raises(BackendNotInstalledError, match=match):
        render_frames(fake_mujoco_run, width=64, height=48, every=0.5)
    with pytest.warns(UserWarning, match="matplotlib"):  # --video still works
        out = save_video(fake_mujoco_run, tmp_path / "v.gif", every=0.5, width=64, height=48)
    assert out.read_bytes()[:4] == b"GIF8"


def test_mujoco_frames_of_a_jaco_run(jaco_run, gl, tmp_path):
    frames = render_frames(jaco_run, width=160, height=120, every=0.1)
    assert len(frames) == 3
    f = frames[-1]
    assert f.shape == (120, 160, 3) and f.dtype == np.uint8
    assert f.std() > 10  # not a blank image
    red = (f[..., 0] > 150) & (f[..., 1] < 80) & (f[..., 2] < 80)
    assert red.sum() > 20  # the locked θ3 is marked
    out = save_video(jaco_run, tmp_path / "jaco.gif", every=0.1, width=160, height=120)
    with Image.open(out) as im:
        assert im.n_frames == 3


def test_stroboscopic_legend_swatch_matches_the_links_and_r_d_is_on_top(kin_run):
    from matplotlib.colors import to_rgba
    from matplotlib.lines import Line2D

    fig = plot_stroboscopic(kin_run, every=0.25)
    (ax,) = fig.axes
    (arm,) = [c for c in ax.collections if c.get_gid() == "arm-poses"]
    n = kin_run.config.robot.n
    link_colors = [tuple(c[:3]) for c in arm.get_colors()[:n]]  # first pose: links 1..n
    legend = ax.get_legend()
    assert legend.get_texts()[0].get_text().endswith(f"links 1–{n}")
    # the swatch of the arm entry (drawn first) is one short line per link, in their colours
    drawn = [tuple(to_rgba(ln.get_color())[:3]) for ln in legend.findobj(Line2D)[:n]]
    np.testing.assert_allclose(drawn, link_colors, atol=1e-6)
    rd = next(ln for ln in ax.lines if ln.get_label() == "desired $r_d$")
    re = next(ln for ln in ax.lines if ln.get_label() == "actual $r_e$")
    assert not ax.computed_zorder and rd.get_zorder() > re.get_zorder()


@pytest.mark.skipif(animation.ffmpeg_executable() is None, reason="needs imageio-ffmpeg")
def test_cli_video_mp4_is_an_mp4_and_warns_in_one_line(tmp_path, capsys):
    from dmfftc.cli import main

    out = tmp_path / "acc.mp4"
    assert main(["run", "paper-B", "--duration", "0.3", "--video", str(out)]) == 0
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container, not a GIF
    assert not (tmp_path / "acc.gif").exists()
    err = capsys.readouterr().err
    assert "UserWarning" not in err and "warnings.warn" not in err


def test_cli_video_problems_fail_before_the_run(tmp_path, capsys, monkeypatch):
    from dmfftc.cli import main

    assert main(["run", "paper-B", "--video", str(tmp_path / "v.avi")]) == 2
    monkeypatch.setattr(animation, "ffmpeg_executable", lambda: None)
    assert main(["run", "paper-B", "--video", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("dmfftc: error: ") for line in err)
    assert "imageio-ffmpeg" in err[1]
    assert list(tmp_path.iterdir()) == []
