"""The 3D viewer (rfemb.view, `rfemb view`): what is drawn and where, and the page in a real browser.

The browser tests start the viewer on a free loopback port and open it in headless Chromium
(Debian's ``chromium``, driven by playwright without a browser download of its own); they are
skipped, with the reason, only where Chromium or playwright is absent. `.ci/run` installs
Debian's chromium first when it can.
"""

from __future__ import annotations

import io
import shutil
import sys
import time

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb.dynamics import frame_position
from rfemb.io import load_result, load_scenario, save_result

pytest.importorskip("viser")

from rfemb.view import Motion, layout_of, motion_of, poses, simulate_motion  # noqa: E402
from rfemb.view._poses import magnified, quaternions  # noqa: E402


@pytest.fixture(scope="module")
def spatial():
    return load_scenario("spatial")


@pytest.fixture(scope="module")
def spatial_run(spatial):
    """The spatial scenario's simulation (sampled on the display grid) and its Motion."""
    result = spatial.simulate(sample_dt=0.01)
    return result, motion_of(spatial, result)


def _matrices(wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(wxyz, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def test_quaternions_round_trip(rng):
    """Shepperd's method gives back every rotation (all four branches, near-π angles included) to 1e-12."""
    A = rng.normal(size=(200, 3, 3))
    Q, _ = np.linalg.qr(A)
    R = Q * np.sign(np.linalg.det(Q))[:, None, None]
    R[:3] = np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])
    q = quaternions(R)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    assert np.abs(_matrices(q) - R).max() < 1e-12


@pytest.mark.slow
def test_layout_reads_the_real_cross_sections(spatial):
    """Spatial: element data, d = 2·sqrt(2·J_axial/m) = 0.02 m, RFE_0 = 0.1 m (1.6 m beam, SDE 1 at 0.1 m);
    gantry: "20 mm" from physics, RFE_0 = Δ/2 = 1.2 m / 24; both rods, one link per arm."""
    look = layout_of(spatial).look
    assert look.round and look.width1 == pytest.approx(0.02, rel=1e-9) and look.clamp == pytest.approx(0.1, abs=1e-12)
    pytest.importorskip("yourdfpy")
    gantry = layout_of(load_scenario("gantry")).look
    assert gantry.round and gantry.width1 == pytest.approx(0.02) and gantry.clamp == pytest.approx(0.05, abs=1e-12)


def test_layout_strip_section(tmp_path):
    """A model file's rectangular `section` is drawn as a strip: widths sqrt(12·I/A) (80 mm × 1 mm)."""
    pytest.importorskip("yourdfpy")
    from importlib.resources import files

    w, h = 0.08, 0.001
    section = f"section = {{ area = {w * h}, I1 = {w * h**3 / 12}, I2 = {h * w**3 / 12}, J = 1e-12 }}"
    text = (files("rfemb") / "io" / "models" / "gantry.toml").read_text().replace('diameter = "20 mm"', section)
    path = tmp_path / "strip.toml"
    path.write_text(text)
    look = layout_of(load_scenario(path)).look
    assert not look.round
    assert look.width1 == pytest.approx(w, rel=1e-9) and look.width2 == pytest.approx(h, rel=1e-9)


def test_poses_chain_the_elements_to_the_tip(spatial, spatial_run):
    """Elements meet end to end along their own axis, RFE_m ends at the model's tip frame (×1), and
    magnifying is the same as drawing the SDE coordinates scaled (×25)."""
    _, motion = spatial_run
    layout = layout_of(spatial)
    q = motion.q[::40]
    shown = poses(spatial.model, layout, q, 1.0)
    direction = _matrices(shown.element_wxyz)[..., :, 0]
    ends = shown.element_start + shown.element_length[..., None] * direction
    assert np.abs(ends[:, :-1] - shown.element_start[:, 1:]).max() < 1e-12
    assert np.abs(ends[:, -1] - frame_position(spatial.model, q, spatial.tip_frame)).max() < 1e-12
    assert np.abs(shown.tip - ends[:, -1]).max() < 1e-12
    big = poses(spatial.model, layout, q, 25.0)
    same = poses(spatial.model, layout, magnified(layout, q, 25.0), 1.0)
    assert np.array_equal(big.element_start, same.element_start)
    assert np.array_equal(big.link_end, poses(spatial.model, layout, q, 1.0).link_end)  # the robot is not magnified


def test_motion_phases_residual_and_deflection(spatial, spatial_run):
    """Phases A/B/C split at t_bo, t_bf; the residual is the scenario's exact one; the tip deflection
    is the tip minus the rigid beam's tip (static sag ≈ -12.5 mm at rest: 1.6 m rod, EI = 1586 N·m²)."""
    result, motion = spatial_run
    assert motion.residual == spatial.residual(result).tip_range
    assert [motion.phase(t) for t in (0.0, spatial.t_brake + 0.01, spatial.t_stop + 0.01)] == ["A", "B", "C"]
    assert motion.t[1] - motion.t[0] == pytest.approx(0.01)
    assert motion.torques.shape == (motion.t.size, 5) and motion.torque_names[0] == "joint1"
    # a cantilever under its own weight sags w = qL⁴/(8EI) (SDE model within 10 %); the robot's pose tilts it
    q_load = 0.49071 / 0.2 * 9.81
    assert -1.2 * q_load * 1.6**4 / (8 * 1586.5) < motion.tip_deflection[-1] < 0.0


def test_stored_result_is_shown_like_the_simulation(spatial, spatial_run, tmp_path):
    """A result file read back gives the same samples, and a residual from its 1 ms samples within 1 %."""
    result = spatial.simulate()
    path = save_result(tmp_path / "spatial.npz", result, spatial)
    stored = motion_of(spatial, load_result(path))
    exact = spatial.residual(result).tip_range
    assert stored.residual == pytest.approx(exact, rel=1e-2)
    direct = motion_of(spatial, result)
    assert np.abs(stored.q - direct.q).max() < 1e-12


def test_result_of_another_model_is_refused(spatial, spatial_run):
    from rfemb._errors import ModelError

    class Other:
        t, q, driving_torques, driven = np.zeros(2), np.zeros((2, 3)), np.zeros((2, 1)), np.zeros(1, int)

    with pytest.raises(ModelError, match="3 joint coordinates; the model 'spatial' has 21"):
        motion_of(spatial, Other())


def test_cli_errors_are_one_line(capsys, monkeypatch):
    """A missing log, a log of 7 joints on a model driving 5, --result with --replay, --magnify outside
    [1, 100]: one line, exit 2; without viser the command says how to install the extra."""
    from pathlib import Path

    log = str(Path(__file__).parent / "data" / "panda_strip_ocp_Z_15cm_1_every2ms.csv.xz")
    assert_one_line_error(
        ["view", "spatial", "--replay", "nosuch.csv"], "nosuch.csv: cannot read the robot log", capsys
    )
    assert_one_line_error(
        ["view", "spatial", "--replay", log], "the log has 7 joints but the model drives only 5", capsys
    )
    assert_one_line_error(["view", "spatial", "--replay", log, "--result", "r.npz"], "not both", capsys)
    assert_one_line_error(["view", "spatial", "--magnify", "500"], "--magnify must lie in [1, 100]", capsys)
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser raises ImportError
    assert_one_line_error(["view", "spatial"], "pip install 'rfemb[view]'", capsys)


@pytest.mark.slow
def test_replayed_log_drives_the_robot_joints():
    """--replay: the Panda's 7 joints follow the log (its commanded motion, exact drives), the beam is
    free, the motion runs to the log's last sample and phase B is the logged motion (Mamedov et al.,
    ICRA 2023, `beam_handling`: tests/data)."""
    from pathlib import Path

    from rfemb.cli._view import replayed
    from rfemb.io import read_robot_log
    from rfemb.model import Piecewise

    path = Path(__file__).parent / "data" / "panda_strip_ocp_Z_15cm_1_every2ms.csv.xz"
    base = load_scenario("panda-strip")
    scenario = replayed(base, path)
    log = read_robot_log(path)
    robot = sorted(base.drives)[: log.joints]
    assert all(isinstance(scenario.drives[j], Piecewise) for j in robot)
    assert scenario.t_end == pytest.approx(log.t[-1]) and scenario.t_stop == pytest.approx(log.t_stop)
    assert 0.0 < scenario.t_brake < scenario.t_stop and scenario.braking_time is None
    assert scenario.solver["method"] == "modal-radau"
    q = np.array([scenario.drives[j](0.3)[0] for j in robot])  # mid-motion: the commanded pose
    assert np.abs(q - log.q_d[np.searchsorted(log.t, 0.3)]).max() < 2e-3


@pytest.mark.slow
def test_live_braking_slider_resimulates(spatial):
    """Moving the braking length re-simulates: the residual shown is that of the new braking length,
    and the change's duration is recorded."""
    from rfemb.view import serve

    viewer = serve(spatial)
    try:
        viewer.live.apply(1.5)
        expected = spatial.with_braking(1.5)
        assert viewer.motion.residual == pytest.approx(expected.residual(expected.simulate()).tip_range, rel=1e-9)
        assert viewer.motion.t_stop == pytest.approx(expected.t_stop)
        assert "mm" in viewer.live.status.content and len(viewer.live.times) == 1
        viewer.live.apply(1.5, 2.0, 1.0)  # damping ×2 reloads the model file with per_sde = 20
        stiffer = load_scenario("spatial", {"beams[0].damping": {"per_sde": 20.0}}).with_braking(1.5)
        assert viewer.motion.residual == pytest.approx(stiffer.residual(stiffer.simulate()).tip_range, rel=1e-9)
    finally:
        viewer.stop()


# ---------------------------------------------------------------- in a real browser

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
LAUNCH_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
WIDTH, HEIGHT = 900, 600
PANEL = 330
"""px at the right edge covered by the control panel (left out of the scene's comparisons)."""


def _beam_pixels(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of the beam's red-orange (230, 60, 20), lit (about (207, 134, 99)) or shaded:
    red over blue, green halfway between (not the amber trace, r - g ≈ 0.3 (r - b); not the red axes,
    g ≈ b; not the grey-blue links, b > r)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r - b > 60) & (r - g > 0.45 * (r - b)) & (g - b > 15)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium); the browser tests need it")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (test extra) drives the browser")
    with sync_api.sync_playwright() as p:
        chrome = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=LAUNCH_FLAGS)
        yield chrome
        chrome.close()


def _screenshot(page) -> np.ndarray:
    """The page as (H, W, 3) uint8, with the client's notice (top left) and logo (bottom left) whited out:
    their orange and red are not the beam."""
    from PIL import Image

    image = np.array(Image.open(io.BytesIO(page.screenshot(timeout=120_000))).convert("RGB"))
    image[:160, :330] = image[-70:, :80] = 255
    return image


def _wait_for(page, condition, timeout: float = 120.0, *, steady: bool = True) -> np.ndarray:
    """Screenshots every second until `condition(image)` holds, on two equal ones in a row if `steady`
    (the client fades the scene in, and software WebGL draws slowly; a playing recording never stands still)."""
    end = time.monotonic() + timeout
    previous = None
    while True:
        image = _screenshot(page)
        still = not steady or (previous is not None and np.abs(image.astype(int) - previous).mean() < 0.05)
        if (still and condition(image)) or time.monotonic() > end:
            return image
        previous = image
        page.wait_for_timeout(1000)


def _keep(image: np.ndarray, name: str) -> None:
    """Save a screenshot under $RFEMB_VIEW_SHOTS (if set), to look at what the test saw."""
    import os

    from PIL import Image

    if os.environ.get("RFEMB_VIEW_SHOTS"):
        Image.fromarray(image).save(os.path.join(os.environ["RFEMB_VIEW_SHOTS"], f"{name}.png"))


def _project(camera, point: np.ndarray) -> tuple[float, float]:
    """Pixel (u, v) of a world point in the client's camera (viser: OpenCV axes, vertical fov)."""
    R = _matrices(np.asarray(camera.wxyz, dtype=float))
    x, y, z = R.T @ (point - np.asarray(camera.position, dtype=float))
    f = 0.5 * camera.image_height / np.tan(0.5 * camera.fov)
    return 0.5 * camera.image_width + f * x / z, 0.5 * camera.image_height + f * y / z


@pytest.mark.slow
def test_viewer_draws_robot_and_beam_in_chromium(browser, spatial):
    """The page shows the scene: a non-blank canvas, the beam's colour around the beam's projected
    middle, and a different picture after the time slider moves."""
    from rfemb.view import serve

    viewer = serve(spatial)
    try:
        viewer.seek(0.5)
        page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
        page.goto(viewer.url)
        page.wait_for_selector("canvas", timeout=60_000)
        before = _wait_for(page, lambda im: _beam_pixels(im[:, : WIDTH - PANEL]).sum() > 30)
        _keep(before, "viewer")
        scene = before[:, : WIDTH - PANEL]
        assert scene.std() > 5 and (scene.min(axis=-1) < 230).mean() > 0.01, "the canvas is blank"
        camera = next(iter(viewer.server.get_clients().values())).camera
        shown = viewer.poses
        i = viewer.motion.index(0.5)
        middle = shown.element_start[i, 4] + 0.5 * (shown.element_start[i, 5] - shown.element_start[i, 4])
        u, v = _project(camera, middle)
        assert 0 <= u < WIDTH - PANEL and 0 <= v < HEIGHT, (u, v)
        near = _beam_pixels(before)[int(v) - 25 : int(v) + 26, max(int(u) - 25, 0) : int(u) + 26]
        assert near.sum() >= 5, f"no beam-coloured pixels near the beam's projection ({u:.0f}, {v:.0f})"
        viewer.seek(3.5)
        after = _wait_for(page, lambda im: np.abs(im[:, : WIDTH - PANEL].astype(int) - scene).mean() > 0.5, 30.0)
        assert np.abs(after[:, : WIDTH - PANEL].astype(int) - scene).mean() > 0.5, (
            "moving the time slider changed nothing"
        )
        page.close()
    finally:
        viewer.stop()


@pytest.mark.slow
def test_exported_recording_renders_offline(browser, spatial, spatial_run, tmp_path):
    """`--export`: one HTML file of about a megabyte that plays in Chromium from file:// (no server) and
    draws the beam."""
    from rfemb.cli import main

    assert main(["view", "spatial", "--export", str(tmp_path / "rec")]) == 0
    path = tmp_path / "rec" / "index.html"
    assert 0.5e6 < path.stat().st_size < 5e6
    page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    page.goto(path.as_uri())
    page.wait_for_selector("canvas", timeout=60_000)
    image = _wait_for(page, lambda im: _beam_pixels(im).sum() > 30, steady=False)
    _keep(image, "recording")
    assert _beam_pixels(image).sum() > 30, "the recording shows no beam"
    page.close()


def test_simulate_motion_samples_on_the_display_grid(spatial):
    """simulate_motion samples every 10 ms from 0 to t_end."""
    motion = simulate_motion(spatial.with_braking(1.0))
    assert isinstance(motion, Motion)
    assert motion.t[0] == 0.0 and motion.t[-1] == pytest.approx(spatial.with_braking(1.0).t_end)
    assert np.allclose(np.diff(motion.t)[:-1], 0.01)
