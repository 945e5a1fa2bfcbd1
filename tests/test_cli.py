"""The command line: listing, running, and bad input answered by one line and exit code 2."""

import re

import pytest
from helpers import assert_usage_error, replicate

from replicate.cli import main
from replicate.experiments import EXPERIMENTS_DIR, load
from replicate.platforms.arm_config import load_cell

A1 = (EXPERIMENTS_DIR / "A1.toml").read_text()


def test_list_prints_one_line_per_experiment_then_the_cells():
    result = replicate("list")
    assert result.returncode == 0
    experiments, cells = result.stdout.split("\n\n")
    rows = [line.split()[:2] for line in experiments.splitlines()]
    assert [name for name, _ in rows] == [
        load(p).name for p in sorted(EXPERIMENTS_DIR.glob("*.toml"))
    ]
    assert {"A1", "A7", "B5"} <= {name for name, _ in rows}
    assert {where for _, where in rows} == {"free_camera", "viper850"}
    listed = [line.split(" (the default")[0].split(maxsplit=2) for line in cells.splitlines()[1:]]
    shipped = sorted(p.stem for p in (EXPERIMENTS_DIR / "cells").glob("*.toml"))
    robots = [str(load_cell(name).robot) for name in shipped]
    assert listed == [[name, "robot", robot] for name, robot in zip(shipped, robots, strict=True)]
    assert {"panda", "viper850"} <= set(robots)


def test_run_writes_the_default_log_and_prints_the_summary(tmp_path):
    result = replicate("run", "A4", "--features", "sp", "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "logs" / "A4-sp.mcap").stat().st_size > 0
    for field in ("converged", "steps", "final |e|", "final pose error", "max |v|", "cond(L_v)"):
        assert field in result.stdout


def test_run_a_users_file_with_out(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text(A1.replace('name = "A1"', 'name = "mine"').replace("5000", "10"))
    result = replicate("run", str(mine), "--out", str(tmp_path / "x.mcap"), "--quiet")
    assert result.returncode == 0, result.stderr
    assert "mine s_sp: max_steps" in result.stdout
    assert (tmp_path / "x-sp.mcap").exists() and (tmp_path / "x-pp.mcap").exists()


def edited(old: str, new: str) -> str:
    assert old in A1
    return A1.replace(old, new)


BAD_CLAIMS = {  # refused as the file is read (in-process: each case costs no interpreter)
    "claims of a set not run": (
        edited("[paper.claims.sp.converges]", "[paper.claims.us.converges]"),
        "paper.claims.us: not a feature set of this experiment",
    ),
    "an unknown claim": (
        edited("[paper.claims.sp.converges]", "[paper.claims.sp.looks_nice]"),
        "paper.claims.sp.looks_nice: unknown claim; give its kind, one of converges,",
    ),
    "an unknown kind": (
        edited("[paper.claims.sp.converges]", '[paper.claims.sp.mine]\nkind = "nice"'),
        "paper.claims.sp.mine.kind: unknown value 'nice'; choose one of converges,",
    ),
    "a bound out of range": (
        edited("tolerance = 1e-9  # round-off", "tolerance = -1.0  # round-off"),
        "paper.claims.sp.distances_constant.tolerance must be in [0, 1]",
    ),
    "a bound that is not finite": (
        edited("min_v_m_s = 0.1", "min_v_m_s = nan"),
        "paper.claims.pp.translates.min_v_m_s: expected a finite number",
    ),
    "an unknown key in a claim": (
        edited("min_change = 0.01", "min_change = 0.01\nmax_change = 2.0"),
        "paper.claims.pp.features_vary: unknown key 'max_change'",
    ),
    "a note of many lines": (
        edited("min_change = 0.01", 'min_change = 0.01\nnote = """a\nb"""'),
        "paper.claims.pp.features_vary.note: expected one line",
    ),
    "a comparison with a set not run": (
        edited('features = ["sp", "pp"]', 'features = ["sp"]').replace(
            "[paper.claims.pp.converges]",
            "[paper.claims.sp.straighter_path]\n[paper.claims.pp.converges]",
        ),
        "straighter_path: compares with s_pp, which this experiment does not run",
    ),
    "a variant of a free-camera run": (
        edited(
            "[paper.claims.sp.converges]",
            "[paper.claims.sp.converges]\n[paper.claims.sp.hand_eye_cause]",
        ),
        "the exact_eMc variant needs a robot experiment",
    ),
}
BAD_FILES = {
    "malformed": ("gain = = 1", "not valid TOML"),
    "incomplete": (A1.replace("dt = 0.01  # control period (s)\n", ""), "missing key 'dt'"),
    "unknown key": (edited("gain = 1.0", "gain = 1.0\ngian = 2.0"), "unknown key 'gian'"),
    "negative gain": (edited("gain = 1.0", "gain = -1.0"), "control.gain must be in (0, 1000]"),
    "negative dt": (edited("dt = 0.01", "dt = -0.01"), "control.dt must be in (0, 10]"),
    "two points": (edited("[0.0, 0.5, 0.3], ", ""), "three or more"),
    "four points for s_sp": (
        edited("[0.0, 0.5, 0.3], ", "[0.0, 0.5, 0.3], [0.1, 0.1, 0.3], "),
        "exactly three points",
    ),
    "aligned": (
        re.sub(r"points = \[.*\]", "points = [[0, 0, 0.3], [0.1, 0, 0.3], [0.3, 0, 0.3]]", A1),
        "aligned",
    ),
    "bad choice": (edited('matrix = "current"', 'matrix = "curent"'), "choose one of"),
    "wrong type": (edited("max_steps = 5000", 'max_steps = "many"'), "expected int"),
    # issue 15's examples: non-finite and extreme numbers, booleans, geometry, paths
    "huge dt": (edited("dt = 0.01", "dt = 1e12"), "control.dt must be in (0, 10]"),
    "infinite dt": (edited("dt = 0.01", "dt = inf"), "expected a finite number"),
    "infinite gain": (edited("gain = 1.0", "gain = inf"), "expected a finite number"),
    "nan in a point": (edited("[0.0, 0.5, 0.3], ", "[nan, 0.5, 0.3], "), "finite"),
    "true in a point": (edited("[0.0, 0.5, 0.3], ", "[true, 0.5, 0.3], "), "scene.points"),
    "true in pair": (edited("pair = [0, 1]", "pair = [true, 1]"), "control.pair"),
    "nan noise": (edited("seed = 0", "seed = 0\n[faults]\npixel_noise_px = nan"), "finite"),
    "negative seed": (edited("seed = 0", "seed = -1"), "seed must be an integer in [0"),
    "nested 5000 deep": ("x = " + "[" * 5000 + "]" * 5000, "nested too deeply"),
    "target behind the desired camera": (
        edited("translation = [0.0, 0.0, 2.35]", "translation = [0.0, 0.0, -2.35]"),
        "desired pose: point(s) 0, 1, 2 behind the camera",
    ),
    "camera in the points' plane": (  # a fish-eye sees there; the features are undefined
        edited("translation = [0.0, 0.0, 2.35]", "translation = [0.0, 0.0, -0.3]").replace(
            'model = "perspective"', 'model = "unified"\nxi_m = 1.71'
        ),
        "desired pose: the camera centre lies in the plane of the points",
    ),
    "a name that leaves logs/": (edited('name = "A1"', 'name = "../../x"'), "not a plain name"),
    "a believed image size": (A1 + "\n[camera.believed]\nwidth = 320\n", "unknown key 'width'"),
    "a believed focal length of 0.5 px": (
        A1 + "\n[camera.believed]\nfu = 0.5\n",
        "camera.believed.fu must be in [1, 100000]",
    ),
    "a believed xi_m of a perspective camera": (
        A1 + "\n[camera.believed]\nxi_m = 0.5\n",
        "camera.believed: unknown key 'xi_m'",
    ),
    "an infinite k1": (edited("height = 480", "height = 480\nk1 = inf"), "finite number"),
    "a k1 of 2": (edited("height = 480", "height = 480\nk1 = 2.0"), "camera.k1 must be in [-1, 1]"),
    "a distortion that folds the image": (
        edited("height = 480", "height = 480\nk1 = -1.0"),
        "camera: the distortion k1, k2, k3 folds the image over itself",
    ),
    "a believed p1 of 0.5": (
        A1 + "\n[camera.believed]\np1 = 0.5\n",
        "camera.believed.p1 must be in [-0.1, 0.1]",
    ),
    "a believed lens that folds the image": (
        A1 + "\n[camera.believed]\nk1 = -1.0\n",
        "camera.believed: the distortion k1, k2, k3 folds the image over itself",
    ),
    "a believed nan k2": (A1 + "\n[camera.believed]\nk2 = nan\n", "finite number"),
    "a fish-eye's distortion": (
        edited("height = 480", "height = 480\nk1 = 0.1").replace(
            'model = "perspective"', 'model = "unified"\nxi_m = 1.71'
        ),
        "camera: unknown key 'k1'",
    ),
    "a negative latency": (
        A1 + "\n[sensing]\nlatency_steps = -1\n",
        "sensing.latency_steps must be an integer in [0, 1000]",
    ),
    "claims that are not strings": (
        edited("[paper.claims]", "[paper.claims]\nus = [1, 2]"),
        "paper.claims",
    ),
}
B1 = (EXPERIMENTS_DIR / "B1.toml").read_text()
ROBOT_BAD_FILES = {  # refused by run before pybullet starts (sweeps refuse robot files anyway)
    "supersampling 1000": (
        B1.replace("supersampling = 2", "supersampling = 1000"),
        "vision.supersampling must be an integer in [1, 8]",
    ),
    "a 100000 px image": (B1.replace("width = 640", "width = 100000"), "camera.width"),
    "the arm stated in the experiment": (
        B1.replace("[hand_eye]", '[arm]\nmode = "dynamic"\n\n[hand_eye]'),
        "[arm], [hand_eye.true] and [hand_eye.believed] are a cell's: move them to a cell file",
    ),
    "no hand-eye error": (B1.replace("[hand_eye.error]", "[hand_eye.errors]"), "hand_eye"),
    "an unknown cell": (
        B1.replace("seed = 0", 'seed = 0\ncell = "ur5"'),
        "cell: unknown cell 'ur5'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES | ROBOT_BAD_FILES))
def test_bad_experiment_file_is_one_line_and_exit_2(tmp_path, case):
    text, message = (BAD_FILES | ROBOT_BAD_FILES)[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = replicate("run", str(path), "--quiet", cwd=tmp_path)
    assert_usage_error(result, message)
    assert not (tmp_path / "logs").exists()  # refused before any run


@pytest.mark.parametrize("case", BAD_CLAIMS)
def test_bad_claims_are_one_line_and_exit_2_before_any_run(tmp_path, capsys, case):
    text, message = BAD_CLAIMS[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", str(path), "-q", "-o", str(tmp_path / "logs/")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("run", "A9"), "unknown experiment 'A9'"),
        (("run", "9"), "B5 (1..5 for the robot runs) or a .toml file"),
        (("run", "nonexistent.toml"), "no such experiment file"),
        (("run", "A1", "--features", "qq"), "invalid choice"),
        (("frobnicate",), "invalid choice"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(args, message):
    result = replicate(*args)
    assert_usage_error(result, message)


def test_out_is_a_directory_when_it_ends_with_a_slash(tmp_path):
    result = replicate("run", "A4", "--features", "sp", "-q", "-o", "new/", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "new" / "A4-sp.mcap").exists()
    # under the summary, the verdicts of the paper's claims on the run (A4's s_sp: five)
    claims = result.stdout[result.stdout.index("  paper's claims") :].splitlines()
    assert claims[0].startswith("  paper's claims    4 of 5 pass")
    assert [line.split()[:2] for line in claims[1:]] == [
        ["PASS", "converges:"], ["FAIL", "oscillation:"], ["PASS", "camera_path:"],
        ["PASS", "exponential_decay:"], ["PASS", "features_vary:"],
    ]  # fmt: skip
    result = replicate("run", "A4", "--features", "sp", "-q", "-o", "named", cwd=tmp_path)
    assert result.returncode == 0 and (tmp_path / "named.mcap").exists()
