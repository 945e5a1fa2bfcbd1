"""The paper's figures from synthetic logs (tests/synthetic.py, no run): every kind written
for a robot-like log (camera images on /desired_image and /image) and a free-camera one,
no empty panel (no camera images without them, no cond(L_v) for s_pp), one 3D plot with
both runs' paths, shared y-scales, symlog for a spike, upright 3D labels, and the report's
PNG at 150 dpi or more."""

from __future__ import annotations

import base64
import re
import struct
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from matplotlib.figure import Figure
from synthetic import CAMERA, perspective, rewritten, synthetic_log, unit_vectors

from replicate.analysis import load_log, load_logs, plots, table
from replicate.analysis.report import Section, report_html
from replicate.cli import main
from replicate.experiments import resolve
from replicate.log import RunDescription

SP = RunDescription("sp", tuple(f"ps{i}{a}" for i in range(3) for a in "xyz"), 3, (), CAMERA)
PP = RunDescription("pp", tuple(f"{a}{i}" for i in range(3) for a in "xy"), 3, (), CAMERA)
ROBOT = replace(SP, joint_names=tuple(f"joint{i}" for i in range(1, 7)))
IMAGES = ("/desired_image", "/image")


@pytest.fixture
def robot(tmp_path) -> Path:
    """A robot-like run: joints, cond(L_v), the desired image and an image every step."""
    return synthetic_log(tmp_path / "R-sp.mcap", ROBOT, unit_vectors, cond_Lv=True,
                         images=IMAGES, name="R")  # fmt: skip


@pytest.fixture
def free(tmp_path) -> tuple[Path, Path]:
    """s_sp and s_pp of one free-camera experiment (the same scene, no images)."""
    return (synthetic_log(tmp_path / "S-sp.mcap", SP, unit_vectors, cond_Lv=True),
            synthetic_log(tmp_path / "S-pp.mcap", PP, perspective))  # fmt: skip


def empty_axes(fig: Figure) -> list:
    return [ax for ax in fig.axes if not ax.has_data()]


def titles(fig: Figure) -> list[str]:
    return [ax.get_title() for ax in fig.axes]


def test_plot_writes_every_figure_kind_of_a_robot_and_a_free_camera_log(robot, free, tmp_path):
    out = tmp_path / "figures"
    assert main(["plot", str(robot), *map(str, free), "--out", str(out)]) == 0
    written = {p.name for p in out.iterdir()}
    assert written == {f"R-sp-{kind}.png" for kind in plots.SINGLE} | {
        f"S-{f}-{kind}.png" for f in ("sp", "pp") for kind in plots.SINGLE
    } - {"S-sp-images.png", "S-pp-images.png", "S-pp-cond.png"} | {"S-comparison.png"}
    for name in written:
        data = (out / name).read_bytes()
        assert data.startswith(b"\x89PNG") and png_dpi(data) >= 150, name


def test_the_robot_figures_show_the_desired_and_the_initial_camera_images(robot):
    log = load_log(robot)
    assert set(plots.camera_images(log)) == set(IMAGES)
    assert plots.camera_images(log)["/image"].shape == (CAMERA["height"], CAMERA["width"])
    for fig in (plots.figure("images", log), plots.comparison([log])):
        shown = [ax for ax in fig.axes if ax.get_images()]
        assert [ax.get_title() for ax in shown] == [
            "(a) desired image, perspective",
            "(b) initial image, perspective",
        ]
        for ax in shown:  # each point's trajectory, its detected and its desired pixel
            paths = [line for line in ax.get_lines() if line.get_label().startswith("point")]
            assert len(paths) == 3 and all(len(line.get_xdata()) == 12 for line in paths)
            assert ax.get_xlim() == (-0.5, CAMERA["width"] - 0.5)
        assert not empty_axes(fig)


def test_a_log_without_images_has_no_image_panel(free, robot, tmp_path):
    sp = load_log(free[0])
    assert plots.camera_images(sp) == {} and "images" not in plots.kinds(sp)
    with pytest.raises(plots.LogError, match="no images figure"):
        plots.figure("images", sp)
    fig = plots.comparison([sp])
    assert not [ax for ax in fig.axes if ax.get_images()] and not empty_axes(fig)
    # a robot log older than /desired_image: the initial image alone
    older = synthetic_log(tmp_path / "O-sp.mcap", ROBOT, unit_vectors, images=("/image",))
    log = load_log(older)
    assert "images" in plots.kinds(log)
    fig = plots.figure("images", log)
    assert titles(fig) == ["(b) initial image, perspective"] and not empty_axes(fig)


def test_an_image_that_is_not_a_png_of_the_camera_size_is_left_out(robot, tmp_path):
    small = base64.b64encode(cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1]).decode()
    data = {"/desired_image": base64.b64encode(b"not a png").decode(), "/image": small}

    def edit(topic: str, m: dict) -> dict:
        return m | {"data": data[topic]} if topic in data else m

    log = load_log(rewritten(robot, tmp_path / "odd-sp.mcap", message=edit))
    assert plots.camera_images(log) == {} and "images" not in plots.kinds(log)
    assert not [ax for ax in plots.comparison([log]).axes if ax.get_images()]


def test_s_pp_has_no_cond_panel_and_both_paths_share_one_3d_plot(free):
    sp, pp = load_logs(free)
    assert "cond" not in plots.kinds(pp)
    fig = plots.comparison([sp, pp])
    assert not empty_axes(fig)
    assert sum("condition number" in t for t in titles(fig)) == 1
    (ax3d,) = [ax for ax in fig.axes if ax.name == "3d"]
    paths = [line.get_label() for line in ax3d.get_lines() if line.get_label().startswith("s_")]
    assert paths == ["s_sp: converged", "s_pp: converged"]
    # image trajectories, 3D, errors, v and w for both, cond for s_sp: 2 * 4 + 1 + 1
    assert len(fig.axes) == 10
    for title in ("errors", "translational velocity", "rotational velocity"):
        pair = [ax for ax in fig.axes if ax.get_title().endswith(title)]
        assert len(pair) == 2 and pair[0].get_ylim() == pair[1].get_ylim(), title


def test_the_3d_axis_labels_are_upright(free):
    ax = plots.figure("trajectory", load_log(free[0])).axes[0]
    assert [a.label.get_rotation() for a in (ax.xaxis, ax.yaxis, ax.zaxis)] == [0, 0, 90]
    assert not any(a.get_rotate_label(a.label.get_text()) for a in (ax.xaxis, ax.yaxis, ax.zaxis))


def test_a_spike_is_drawn_on_a_symlog_axis_and_a_smooth_curve_on_a_linear_one():
    t = np.linspace(0, 10, 1001)
    smooth = np.exp(-t)
    spiked = smooth.copy()
    spiked[100] = 40.0  # one step, 40 times the rest
    for curve, scale in ((smooth, "linear"), (spiked, "symlog")):
        ax = Figure().add_subplot()
        ax.plot(t, curve, gid=plots.CURVE)
        ax.set_title("v")
        plots._scale([ax], plots.Scale(span=plots.MIN_SPAN))
        assert ax.get_yscale() == scale
        assert ax.get_ylim()[1] >= curve.max()
    assert ax.get_title() == "v (symlog axis: linear within ±1)"


def png_dpi(data: bytes) -> float:
    """The resolution a PNG's pHYs chunk states (dots per inch)."""
    at = data.index(b"pHYs")
    x, y, unit = struct.unpack(">IIB", data[at + 4 : at + 13])
    assert unit == 1 and x == y  # per metre
    return x * 0.0254


def test_the_report_figures_are_150_dpi_pngs(free):
    logs = load_logs(free)
    a2 = resolve("A2")
    exp = replace(a2, name="S", title="synthetic", paper=replace(a2.paper, claims={}))
    page = report_html([Section(exp, logs, table(logs))])
    (data,) = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    png = base64.b64decode(data)
    assert png_dpi(png) >= 150
    width, height = struct.unpack(">II", png[16:24])  # IHDR
    inches = plots.comparison(logs).get_size_inches()
    assert width >= 150 * inches[0] - 1 and height >= 150 * inches[1] - 1
