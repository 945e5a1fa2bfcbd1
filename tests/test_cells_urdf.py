"""Cells whose robot is read from a URDF (an ``[arm.robot]`` table): the shipped KUKA iiwa
and xArm6 cells, a user's own arm from its URDF and cell file alone, their refusals in one
line naming the cell file, and their logs read back, analysed, plotted and described for
Foxglove from the run's own description."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pybullet_data
import pytest
from helpers import assert_usage_error, replicate

from replicate.analysis import load_log
from replicate.analysis.load import read_messages
from replicate.cli import main
from replicate.config import ExperimentError
from replicate.experiments import resolve
from replicate.platforms.arm_config import load_cell
from replicate.robots import UrdfRobotSpec, robot_model
from replicate.runner import run
from replicate.servo import RunSummary

URDF_CELLS = {"iiwa": "kuka_iiwa/model.urdf", "xarm6": "xarm/xarm6_robot_white.urdf"}
CI_RUNS = {"iiwa": "B1", "xarm6": "B2"}  # one experiment per cell in CI; the rest: slow
RUNS = [
    pytest.param(cell, f"B{n}", marks=() if CI_RUNS[cell] == f"B{n}" else pytest.mark.slow)
    for cell in URDF_CELLS
    for n in range(1, 6)
]
ARM_JOINTS = [  # a user's 6-joint arm: name, origin in the parent link (m), axis, limit (rad)
    ("j1", "0 0 0.1", "0 0 1", 3.0),
    ("j2", "0 0 0.25", "0 1 0", 3.0),
    ("j3", "0 0 0.45", "0 1 0", 3.0),
    ("j4", "0 0 0.4", "0 0 1", 6.0),
    ("j5", "0 0 0.05", "0 1 0", 3.0),
    ("j6", "0 0 0.05", "0 0 1", 6.0),
]
LIGHT = '<material name="light"><color rgba="0.8 0.8 0.8 1"/></material>'  # not a dot


def movable_joints(urdf: Path) -> list[str]:
    """The URDF's non-fixed joints in file order (the shipped arms list them base to tool)."""
    root = ET.parse(urdf).getroot()
    return [j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"]


def arm_urdf() -> str:
    """A small 6R arm (waist, shoulder, elbow, three wrist joints) of boxes, its flange
    ``tool`` 3 cm past the last joint."""
    links = [f'<link name="base"><visual><geometry><cylinder radius="0.06" length="0.1"/>'
             f"</geometry>{LIGHT}</visual></link>"]  # fmt: skip
    joints, parent = [], "base"
    for i, (name, xyz, axis, limit) in enumerate(ARM_JOINTS, 1):
        links.append(f'<link name="l{i}"><visual><origin xyz="0 0 0.02"/><geometry>'
                     f'<box size="0.04 0.04 0.04"/></geometry>{LIGHT}</visual></link>')  # fmt: skip
        joints.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/>'
            f'<limit lower="{-limit}" upper="{limit}" effort="100" velocity="2"/></joint>'
        )
        parent = f"l{i}"
    links.append('<link name="tool"/>')
    joints.append('<joint name="flange" type="fixed"><parent link="l6"/><child link="tool"/>'
                  '<origin xyz="0 0 0.03"/></joint>')  # fmt: skip
    return '<robot name="tiny_arm">' + "".join(links + joints) + "</robot>"


ARM_CELL = """
[arm]
mode = "kinematic"
physics_dt = 0.002
q_seed = [0.0, 0.59, 1.66, 0.0, 0.89, 2.36]  # elbow up, the flange pointing down

[arm.robot]
urdf = "arm.urdf"  # beside this file
base_link = "base"
tool_link = "tool"

[arm.fMo]  # the Viper's placement: 0.6 m in front, 0.7 m below
translation = [0.6, 0.0, -0.7]
theta_u = [0.0, 0.0, 0.0]

[hand_eye.true]
translation = [0.0, 0.0, 0.06]
theta_u = [0.0, 0.0, 0.0]
"""


def user_cell(folder: Path, cell: str = ARM_CELL) -> Path:
    """The user's arm's URDF and its cell file, side by side in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "arm.urdf").write_text(arm_urdf())
    path = folder / "arm.toml"
    path.write_text(cell)
    return path


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory: pytest.TempPathFactory):
    """Each (cell, experiment) run once (s_sp): its summary and log."""
    cache: dict[tuple[str, str], tuple[RunSummary, Path]] = {}

    def get(cell: str, name: str) -> tuple[RunSummary, Path]:
        if (cell, name) not in cache:
            log = tmp_path_factory.mktemp("cells") / f"{name}-{cell}-sp.mcap"
            cache[cell, name] = (run(resolve(name[1:], cell), "sp", log), log)
        return cache[cell, name]

    return get


@pytest.mark.parametrize("cell", URDF_CELLS)
def test_a_urdf_cell_reads_its_robot_from_the_urdf(cell):
    """The cell's robot is the URDF's chain: its movable joints, in order, and their limits
    as the file states them; the cell's seed has one angle per joint."""
    config = load_cell(cell)
    assert isinstance(config.robot, UrdfRobotSpec) and config.robot.urdf == URDF_CELLS[cell]
    robot = robot_model(config.robot)
    urdf = Path(pybullet_data.getDataPath()) / URDF_CELLS[cell]
    assert robot.urdf_path == urdf.resolve()
    assert list(robot.joint_names) == movable_joints(urdf)
    root = ET.parse(urdf).getroot()
    limits = {
        j.get("name"): [float(j.find("limit").get(k)) for k in ("lower", "upper")]
        for j in root.findall("joint")
        if j.get("type") != "fixed"
    }
    assert np.array_equal(robot.joint_limits, [limits[name] for name in robot.joint_names])
    assert len(config.q_seed) == len(robot.joint_names)


@pytest.mark.parametrize("cell, name", RUNS)
def test_a_urdf_cell_converges(cell_run, cell, name):
    """Within 1 mm and 0.1 deg, the hand-eye error included, every joint farther from its
    limits than the cell's joint margin all along (none stopped the run)."""
    summary, log = cell_run(cell, name)
    q = np.array([m["q"] for m in read_messages(log, "/joints")])
    limits = robot_model(load_cell(cell).robot).joint_limits
    closest = np.degrees(np.minimum(q - limits[:, 0], limits[:, 1] - q)).min()
    print(
        f"{name} {cell}: {summary.status}, {summary.steps} steps, "
        f"{summary.final_translation_m * 1e3:.4f} mm, {summary.final_rotation_deg:.4f} deg, "
        f"closest to a limit {closest:.1f} deg"
    )
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
    assert closest > load_cell(cell).joint_margin_deg


def test_an_iiwa_log_is_read_analysed_and_plotted_by_its_own_description(
    cell_run, tmp_path, capsys
):
    """The log of a 7-joint arm read from a URDF: its joints named and counted from the
    run's description, ``analyze`` and ``plot`` on it, and Foxglove's URDF layer given the
    URDF with every mesh a file:// URI of an existing file, the root link on /tf, and
    /joint_states for the URDF's movable joints."""
    _, log = cell_run("iiwa", CI_RUNS["iiwa"])
    names = movable_joints(Path(pybullet_data.getDataPath()) / URDF_CELLS["iiwa"])
    loaded = load_log(log)
    assert list(loaded.description.joint_names) == names and len(names) == 7
    joints = loaded.frames["/joints"]
    q = np.array([m["q"] for m in read_messages(log, "/joints")])
    assert np.array_equal(joints[[f"q_{name}" for name in names]], q)
    assert main(["analyze", str(log)]) == 0
    assert "converged" in capsys.readouterr().out
    assert main(["plot", str(log), "--out", str(tmp_path)]) == 0
    assert list(tmp_path.glob("*.png"))
    (description,) = read_messages(log, "/robot_description")
    urdf = ET.fromstring(description["data"])
    meshes = [m.get("filename") for m in urdf.iterfind(".//visual/geometry/mesh")]
    assert meshes and all(urlparse(uri).scheme == "file" for uri in meshes)
    assert all(Path(urlparse(uri).path).is_file() for uri in meshes)
    states = read_messages(log, "/joint_states")
    assert [j["name"] for j in states[-1]["joints"]] == names
    assert [j["position"] for j in states[-1]["joints"]] == q[-1].tolist()
    tf = read_messages(log, "/tf")[-1]["transforms"]
    assert ("base", "lbr_iiwa_link_0") in {(t["parent_frame_id"], t["child_frame_id"]) for t in tf}


def test_a_users_own_urdf_arm_servos_from_its_cell_file(tmp_path, monkeypatch):
    """A 6-joint arm written here, its URDF beside its cell file (named relative to the
    cell, run from another folder): B1 converges on it within 1 mm and 0.1 deg."""
    cell = user_cell(tmp_path / "lab")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    exp = resolve("1", str(cell))
    assert exp.platform_config.robot.urdf == str((tmp_path / "lab" / "arm.urdf").resolve())
    summary = run(exp, "sp", tmp_path / "arm.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
    metadata = json.loads(exp.to_json())["platform_config"]["robot"]
    assert metadata["base_link"] == "base" and metadata["tool_link"] == "tool"


BAD_CELLS = {
    "q_seed": (
        ("q_seed = [0.0, 0.59, 1.66, 0.0, 0.89, 2.36]", "q_seed = [0.0, 0.5]"),
        "arm.q_seed: expected a list of 6 numbers, one per joint of the robot, got 2",
    ),
    "missing URDF": (('urdf = "arm.urdf"', 'urdf = "nowhere.urdf"'), "urdf 'nowhere.urdf'"),
    "unknown key": (('base_link = "base"', 'base_link = "base"\nbase = 1'), "unknown key 'base'"),
    "link": (('tool_link = "tool"', 'tool_link = "hand"'), "no link 'hand'"),
    "joint": (('tool_link = "tool"', 'tool_link = "tool"\njoints = ["j9"]'), "'j9'"),
    "base below the root": (
        ('base_link = "base"', 'base_link = "l1"'),
        "base_link 'l1' must be the root link or fixed to it at the identity",
    ),
    "robot name": (
        (
            '[arm.robot]\nurdf = "arm.urdf"  # beside this file\nbase_link = "base"\n'
            'tool_link = "tool"',
            'robot = "ur5"',
        ),
        "arm.robot: unknown value 'ur5'",
    ),
}


@pytest.mark.parametrize("case", BAD_CELLS)
def test_a_bad_urdf_cell_is_refused_in_one_line_naming_its_file(tmp_path, case):
    (old, new), message = BAD_CELLS[case]
    assert old in ARM_CELL
    path = user_cell(tmp_path, ARM_CELL.replace(old, new))
    with pytest.raises(ExperimentError) as error:
        load_cell(str(path))
    assert str(error.value).startswith(f"cell file {path}: ") and message in str(error.value)
    assert "\n" not in str(error.value)


def test_the_command_line_refuses_a_bad_urdf_cell_with_exit_2(tmp_path):
    path = user_cell(tmp_path, ARM_CELL.replace('urdf = "arm.urdf"', 'urdf = "nowhere.urdf"'))
    assert_usage_error(replicate("run", "1", "--cell", str(path)), f"cell file {path}: ")


def test_list_shows_the_urdf_cells(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for cell, urdf in URDF_CELLS.items():
        assert any(line.split()[:3] == [cell, "robot", urdf] for line in out.splitlines())
