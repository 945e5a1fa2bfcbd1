"""Robot cells (experiments/cells/<name>.toml) composed with the robot experiments: the
same experiments as the per-robot files they replace, the believed mounting the cell's
composed with the experiment's hand-eye error, bad cells and cells that cannot run an
experiment refused in one line, ``replicate list`` and ``--robot`` as ``--cell``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import assert_usage_error, replicate

from replicate.cli import main, parser
from replicate.config import Pose
from replicate.experiments import EXPERIMENTS_DIR, resolve, shipped_on
from replicate.geometry import pose
from replicate.platforms.arm_config import Cell, believed, cells, exact_hand_eye, load_cell

BEFORE = json.loads(
    (Path(__file__).parent / "fixtures" / "robot_experiments_before_cells.json").read_text()
)
"""``Experiment.to_json()`` (less ``source``) of B1-B5 as experiments/B*.toml and
experiments/panda/B*.toml stated them before the cells (at f841910)."""
B1 = (EXPERIMENTS_DIR / "B1.toml").read_text()
VIPER = (EXPERIMENTS_DIR / "cells" / "viper850.toml").read_text()


def differences(old: Any, new: Any, where: str = "") -> dict[str, tuple[Any, Any]]:
    """Every leaf at which two JSON values differ, by its path."""
    if isinstance(old, dict) and isinstance(new, dict):
        return {
            path: pair
            for key in sorted(old.keys() | new.keys())
            for path, pair in differences(old.get(key), new.get(key), f"{where}.{key}").items()
        }
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return {
            path: pair
            for i, (a, b) in enumerate(zip(old, new, strict=True))
            for path, pair in differences(a, b, f"{where}[{i}]").items()
        }
    return {} if old == new and type(old) is type(new) else {where: (old, new)}


@pytest.mark.parametrize("key", sorted(BEFORE))
def test_a_cell_with_each_experiment_is_the_experiment_its_old_file_was(key):
    """Field by field, the Viper 850's to the last bit; the Panda's but its name for the
    cell and the believed mounting's x and y, the sums 0.05 + 0.003 and -0.05 - 0.002 (the
    error composed with the mounting), one unit in the last place from the decimal numbers
    its old files wrote."""
    name, cell = key.split()
    exp = resolve(name[1:], None if cell == "viper850" else cell)
    new = json.loads(exp.to_json())
    assert Path(new.pop("source")) == EXPERIMENTS_DIR / f"{name}.toml"
    found = differences(BEFORE[key], new)
    # the audit of issue 19 (after the cells) changed claims: B1's small_translation bound
    found = {path: pair for path, pair in found.items() if not path.startswith(".paper.")}
    if cell == "viper850":
        assert found == {}
        return
    translation = ".platform_config.believed_eMc.translation"
    assert found == {
        f"{translation}[0]": (0.053, 0.05 + 0.003),
        f"{translation}[1]": (-0.052, -0.05 - 0.002),
        ".platform_config.cell": (None, "panda"),
    }
    assert np.nextafter(0.053, 1.0) == 0.05 + 0.003
    assert np.nextafter(-0.052, -1.0) == -0.05 - 0.002


def rotated(translation: list[float], theta_u: list[float]) -> Pose:
    return Pose(np.array(translation), np.array(theta_u))


@pytest.mark.parametrize(
    "mounting",
    [rotated([0.0, 0.0, 0.06], [0.0, 0.0, 0.0]), rotated([0.05, -0.05, 0.12], [0.3, -0.2, 1.1])],
)
def test_the_believed_mounting_is_the_cells_composed_with_the_error(mounting):
    """eMc_hat = eMc' cMc_hat against the product of the homogeneous matrices; a cell's
    own believed mounting takes the place of its true one."""
    error = rotated([0.003, -0.002, 0.004], [0.01745329252, -0.02617993878, 0.00872664626])
    true = rotated([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    cell = Cell(fMo=true, mode="dynamic", physics_dt=0.002, true_eMc=true, believed_eMc=mounting)
    composed = believed(cell, error)
    np.testing.assert_allclose(composed.M, pose(mounting.translation, mounting.theta_u) @ error.M,
                               rtol=0, atol=1e-15)  # fmt: skip
    plain = Cell(fMo=true, mode="dynamic", physics_dt=0.002, true_eMc=mounting)
    assert np.array_equal(believed(plain, error).M, composed.M)


def test_the_exact_calibration_believes_the_cells_true_mounting():
    config = exact_hand_eye(resolve("2", "panda")).platform_config
    assert config.believed_eMc is config.true_eMc
    assert np.array_equal(config.true_eMc.M, load_cell("panda").true_eMc.M)


def test_every_robot_experiment_runs_on_a_cell_under_its_own_name():
    assert [exp.name for exp in shipped_on("panda")] == [f"B{n}-panda" for n in range(1, 6)]
    assert {exp.platform_config.robot for exp in shipped_on("panda")} == {"panda"}
    assert [exp.name for exp in shipped_on("viper850")] == [f"B{n}" for n in range(1, 6)]


def test_robot_is_cell_for_the_shipped_cells():
    run = parser().parse_args
    assert run(["run", "3", "--robot", "panda"]).cell == run(["run", "3", "--cell", "panda"]).cell
    assert (
        resolve("3", "panda").to_json()
        == resolve("3", run(["run", "3", "--robot", "panda"]).cell).to_json()
    )
    assert cells() == ["iiwa", "panda", "viper850", "viper850_eye_to_hand", "xarm6"]


def test_an_experiment_names_its_cell_file_relative_to_itself(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "arm.toml").write_text(
        (EXPERIMENTS_DIR / "cells" / "panda.toml").read_text()
    )
    path = tmp_path / "B1.toml"
    path.write_text(B1.replace("seed = 0", 'seed = 0\ncell = "mine/arm.toml"'))
    exp = resolve(str(path))
    assert exp.name == "B1-arm" and exp.platform_config.cell == str(tmp_path / "mine" / "arm.toml")
    mine, panda = json.loads(exp.to_json()), json.loads(resolve("1", "panda").to_json())
    assert differences(panda, mine) == {
        ".name": ("B1-panda", "B1-arm"),
        ".platform_config.cell": ("panda", exp.platform_config.cell),
        ".source": (str(EXPERIMENTS_DIR / "B1.toml"), str(path)),
    }


BAD_CELLS = {  # a cell file's own keys: refused naming the cell file
    "an unknown key": (VIPER.replace("[arm]", "[arm]\nspeed = 2.0"), "arm: unknown key 'speed'"),
    "a bad mode": (VIPER.replace('mode = "dynamic"', 'mode = "fast"'), "arm.mode: unknown value"),
    "a command delay of 5000 steps": (
        VIPER.replace("physics_dt = 0.002", "physics_dt = 0.002\ncommand_delay_steps = 5000"),
        "arm.command_delay_steps must be an integer in [0, 1000]",
    ),
    "a negative joint acceleration": (
        VIPER.replace("physics_dt = 0.002", "physics_dt = 0.002\nmax_joint_acceleration = -10.0"),
        "arm.max_joint_acceleration must be in (0, 10000]",
    ),
    "an infinite joint acceleration": (
        VIPER.replace("physics_dt = 0.002", "physics_dt = 0.002\nmax_joint_acceleration = inf"),
        "arm.max_joint_acceleration: expected a finite number, got inf",
    ),
    "a velocity time constant of 0 s": (
        VIPER.replace("physics_dt = 0.002", "physics_dt = 0.002\nvelocity_time_constant_s = 0.0"),
        "arm.velocity_time_constant_s must be in (0, 10]",
    ),
    "velocity limits as a string": (
        VIPER.replace("physics_dt = 0.002", 'physics_dt = 0.002\njoint_velocity_limits = "yes"'),
        "arm.joint_velocity_limits",
    ),
    "a seed for 7 joints": (
        VIPER.replace("1.5, 3.141592653589793]", "1.5, 3.141592653589793, 0.0]"),
        "arm.q_seed: expected a list of 6 numbers",
    ),
    "no true mounting": (VIPER.replace("[hand_eye.true]", "[hand_eye.truth]"), "hand_eye: "),
    "an infinite placement": (VIPER.replace("[0.6, 0.0, -0.7]", "[inf, 0.0, -0.7]"), "arm.fMo"),
}


@pytest.mark.parametrize("case", sorted(BAD_CELLS))
def test_a_bad_cell_file_is_one_line_naming_it_and_exit_2(tmp_path, capsys, case):
    text, message = BAD_CELLS[case]
    (tmp_path / "bad.toml").write_text(text)
    assert (
        main(
            ["run", "1", "--cell", str(tmp_path / "bad.toml"), "-q", "-o", str(tmp_path / "logs/")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert f"cell file {tmp_path / 'bad.toml'}: {message}" in err and err.count("\n") == 1, err
    assert not (tmp_path / "logs").exists()


def test_a_physics_step_that_does_not_divide_the_period_is_refused(tmp_path, capsys):
    (tmp_path / "bad.toml").write_text(VIPER.replace("physics_dt = 0.002", "physics_dt = 1e-8"))
    assert main(["run", "1", "--cell", str(tmp_path / "bad.toml"), "-q"]) == 2
    err, cell = capsys.readouterr().err, tmp_path / "bad.toml"
    assert f"whole multiple (1 to 1000) of arm.physics_dt of the cell {cell}" in err


@pytest.mark.parametrize(
    ("cell", "experiment", "message"),
    [  # a target 3 m in front of the base; an initial pose that loses a disc
        (VIPER.replace("[0.6, 0.0, -0.7]", "[3.0, 0.0, -0.7]"), B1, "initial pose unreachable"),
        (
            VIPER,
            B1.replace(
                "translation = [0.0, 0.0, 0.0]\ntheta_u = [0.0872664626",
                "translation = [0.0, 0.0, 0.0]\ntheta_u = [0.5",
            ),
            "outside the image",
        ),
    ],
    ids=["unreachable", "out of image"],
)
def test_a_cell_that_cannot_run_an_experiment_is_refused_naming_both(
    tmp_path, cell, experiment, message
):
    (tmp_path / "far.toml").write_text(cell)
    (tmp_path / "B1.toml").write_text(experiment)
    result = replicate("run", "B1.toml", "--cell", "far.toml", "--quiet", cwd=tmp_path)
    assert_usage_error(result, message)
    assert "B1-far on the cell far.toml: " in result.stderr
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("run", "1", "--cell", "ur5"),
            "--cell: unknown cell 'ur5'; choose one of iiwa, panda, viper850, "
            "viper850_eye_to_hand, xarm6",
        ),
        (("run", "A1", "--cell", "panda"), "--cell: a cell runs robot experiments"),
        (("run", "1", "--cell", "nowhere.toml"), "no such cell file: nowhere.toml"),
        (("run", "1", "--robot", "nowhere.toml"), "argument --robot: invalid choice"),
    ],
)
def test_bad_cell_options_are_one_line_and_exit_2(args, message):
    assert_usage_error(replicate(*args), message)


def test_report_runs_a_cell_and_names_it_where_logs_are_missing(tmp_path, capsys):
    """`report --cell` reports the robot experiments on that cell; the line naming missing
    logs gives the command that makes them, --cell included."""
    args = ["report", "1", "--cell", "panda", "--from-logs", str(tmp_path), "-o", "r.html"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "B1-panda-sp.mcap, B1-panda-sp-exact_eMc.mcap" in err
    assert f"`replicate report B1 --cell panda --log-dir {tmp_path}` runs them" in err


def test_a_cell_runs_missing_variant_is_named_with_its_cell():
    from replicate.analysis.claims.base import Claim
    from replicate.analysis.verdicts import claim_lines

    exp = resolve("B1", "iiwa")
    claim = Claim("hand_eye_cause", "bound", "needs the run B1-iiwa-sp-exact_eMc", None)
    (_, line) = claim_lines(exp, [("sp", claim)], "sp")
    assert line.endswith(f"`replicate report {exp.source} --cell iiwa` runs it")
