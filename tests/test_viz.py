"""Figures, the offline animation in a real browser, and bad Result files."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ocp import solve  # noqa: E402
from viz import figures, write_outputs  # noqa: E402
from viz.animation import export_html  # noqa: E402

pytestmark = pytest.mark.solve  # every test draws a solved Result


@pytest.fixture(scope="module")
def result(models):
    r = solve("supine_to_standing", model=models["pinocchio"], N=30)
    assert r.success, r.summary()
    return r


def not_blank(path) -> bool:
    image = mpimg.imread(path)[..., :3]
    drawn = np.mean(np.any(image < 0.9, axis=-1))  # share of pixels that are not near white
    return drawn > 0.01 and image.std() > 0.05


@pytest.mark.parametrize("name", list(figures.FIGURES))
def test_each_figure_is_written_and_not_blank(result, tmp_path, name):
    fig = figures.FIGURES[name](result)
    path = tmp_path / f"{name}.png"
    fig.savefig(path)
    plt.close(fig)
    assert not_blank(path)


def test_filmstrip_frames_are_evenly_spaced_over_the_whole_motion(result):
    reference = dataclasses.replace(result, t=np.linspace(0.0, 5.0, 101))  # T = 5 s, N = 100
    frames, every = figures._frames(reference)
    assert every == pytest.approx(5 / 7)  # the thesis's 0.71 s: 5 s in 7 gaps
    np.testing.assert_allclose(reference.t[frames], [0.0, 0.7, 1.45, 2.15, 2.85, 3.55, 4.3, 5.0], atol=1e-9)
    for r in (reference, result):  # N = 100 and the fixture's N = 30
        frames, every = figures._frames(r)
        assert frames[0] == 0 and frames[-1] == len(r.t) - 1
        # Each at the node nearest to k T / n, so no two crowd at the end.
        np.testing.assert_allclose(r.t[frames], every * np.arange(len(frames)), atol=(r.t[1] - r.t[0]) / 2 + 1e-9)
    assert figures._frames(reference, period=1.0)[1] == pytest.approx(1.0)
    assert len(figures._frames(reference, period=1.0)[0]) == 6
    short = dataclasses.replace(result, t=np.linspace(0.0, 2.0, 41))  # under FRAMES * FRAME_PERIOD
    frames, every = figures._frames(short)
    assert len(frames) == figures.FRAMES + 1 and every == pytest.approx(2.0 / figures.FRAMES)
    fig = figures.filmstrip(result)
    assert "0.714 s per frame" in fig.axes[0].get_title()
    plt.close(fig)


def circles(fig) -> list:
    """The contact circles a filmstrip drew (hollow markers), as Line2D artists."""
    return [line for line in fig.axes[0].lines if line.get_marker() == "o" and line.get_markerfacecolor() == "none"]


def test_filmstrip_circles_only_the_contacts_that_bear_weight(result):
    fig = figures.filmstrip(result)
    drawn = circles(fig)
    heights = np.array([line.get_ydata()[0] for line in drawn])
    assert drawn and heights.max() < 0.06  # not the hips and hands 0.8 m up in the standing frames
    frames, _ = figures._frames(result)
    assert len(drawn) < len(frames) * len(result.active)  # the last frames stand on the feet alone
    touching = figures.bearing(result, frames)
    assert set(touching[0]) == {result.point_names.index(n) for n in result.active}  # lying: all of them
    assert touching[-1] == []
    assert "contact bearing ≥ 10 N" in fig.axes[0].get_title()
    plt.close(fig)
    # Without active contacts (or with no force on them) nothing is circled, and nothing says so.
    for other in (dataclasses.replace(result, active=()), dataclasses.replace(result, forces=0 * result.forces)):
        fig = figures.filmstrip(other)
        assert circles(fig) == []
        assert ("bearing" in fig.axes[0].get_title()) == bool(other.active)
        plt.close(fig)


def test_hand_forces_stay_visible_where_the_hand_slides(result, tmp_path):
    hand = result.point_names.index("hand")
    forces = result.forces.copy()
    forces[:, hand, 0] = forces[:, hand, 1]  # sliding all along with mu = 1: |F_t| = mu F_n
    fig = figures.contact_forces(dataclasses.replace(result, forces=forces))
    ax = fig.axes[0]
    title = ax.get_title()
    normal = next(line for line in ax.lines if line.get_label().startswith("normal"))
    ax.get_legend().remove()  # its sample of the line would count
    fig.savefig(tmp_path / "forces.png", dpi=80)
    plt.close(fig)
    image = mpimg.imread(tmp_path / "forces.png")[..., :3]
    rgb, alpha = np.array(matplotlib.colors.to_rgb(normal.get_color())), normal.get_alpha() or 1.0
    shown = alpha * rgb + (1 - alpha)  # the normal force's colour over the white axes
    assert np.sum(np.all(np.abs(image - shown) < 0.04, axis=-1)) > 300  # not hidden under F_t
    assert "|F_t| = \\mu F_n$ while it slides" in title  # and the figure says why they meet


def test_overlay_of_two_motions(result, models, tmp_path):
    other = solve("supine_to_standing", model=models["pinocchio"], N=30, pseudo_static=False)
    fig = figures.filmstrip(result, compare=other, labels=("PS+D", "D"))
    fig.savefig(tmp_path / "overlay.png")
    assert "red: D" in fig.axes[0].get_title()
    assert not_blank(tmp_path / "overlay.png")


def orange_pixels(png) -> int:
    """Pixels of the trunk's orange (URDF rgba 0.85 0.45 0.20), whatever the shading."""
    image = (mpimg.imread(png)[..., :3] * 255).astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((r > 120) & (r > g + 40) & (g > b + 20)))


def screenshot(page, png):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Debian's chromium is needed: `bash .ci/run` installs it"
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                    "--enable-unsafe-swiftshader", "--window-size=900,600", "--virtual-time-budget=1500",
                    f"--screenshot={png}", page.as_uri()], capture_output=True, timeout=120, check=True)


def test_offline_page_draws_the_humanoid_in_chromium(result, tmp_path):
    page = export_html(result, tmp_path / "animation.html")
    text = page.read_text()
    assert "MeshCat.Viewer" in text and "http" not in text.split("<script>")[0]
    screenshot(page, tmp_path / "page.png")
    assert orange_pixels(tmp_path / "page.png") > 300
    # The same page without the scene commands draws no humanoid: the check can fail.
    empty = tmp_path / "empty.html"
    empty.write_text(text[: text.index("var commands = [")] + "var commands = [];\n</script></body></html>")
    screenshot(empty, tmp_path / "empty.png")
    assert orange_pixels(tmp_path / "empty.png") < 50  # meshcat's own axes leave a few


def test_write_outputs(result, tmp_path):
    paths = write_outputs(result, tmp_path)
    assert {p.name for p in paths} == {*(f"{n}.png" for n in figures.FIGURES), "animation.html"}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=300)


def test_plot_command_on_a_saved_result(result, tmp_path):
    result.save(tmp_path / "r")
    out = run_cli("plot", str(tmp_path / "r"), "--out", str(tmp_path / "figs"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "figs" / "filmstrip.png").is_file() and (tmp_path / "figs" / "animation.html").is_file()


def test_plot_command_on_missing_or_corrupt_result(tmp_path):
    out = run_cli("plot", str(tmp_path / "nothing"))
    assert out.returncode == 2 and "not a saved Result" in out.stderr and "Traceback" not in out.stderr
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "result.json").write_text("{")
    (tmp_path / "bad" / "result.npz").write_bytes(b"x")
    out = run_cli("plot", str(tmp_path / "bad"))
    assert out.returncode == 2 and "corrupt Result" in out.stderr


def test_live_viewer_receives_the_scene_and_animation(result):
    from viz.animation import show

    vis = show(result)
    try:
        assert vis.url().startswith("http://127.0.0.1:")
        scene = vis.static_html()  # the server's copy of everything it was sent
        # Five link boxes, the ground, the force arrows and the animation.
        assert scene.count("handle_command_bytearray") >= 5 + 1 + len(result.active) + 1
    finally:
        vis.window.server_proc.kill()  # show() started this server
