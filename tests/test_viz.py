"""Figures, the offline animation in a real browser, and bad Result files."""

from __future__ import annotations

import shutil
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ocp.solver import solve  # noqa: E402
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


def test_filmstrip_frames_every_071_s(result):
    frames = figures._frames(result, figures.FRAME_PERIOD)
    np.testing.assert_allclose(np.diff(result.t[frames])[:-1], 0.71, atol=result.t[1] + 1e-9)
    assert frames[-1] == len(result.t) - 1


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
