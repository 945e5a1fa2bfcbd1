"""``replicate study``: a tiny study of robot experiment 1 (two drawn runs and the reference,
both feature sets, six control steps each) gives the same table on one worker, on two, on
a Dask cluster, and stopped by SIGINT then resumed; bad study files are refused in one
line with exit code 2 before anything runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from replicate.cli import main
from replicate.config import ExperimentError
from replicate.control import DepthModel
from replicate.executor import local_runner
from replicate.experiments import Experiment
from replicate.geometry import inverse, theta_u
from replicate.study import Draw, base_experiment, base_factors, draw, load, run_study, variant

TINY = """
name = "tiny"
title = "a tiny study for the tests"
experiment = "1"
n = 2
seed = 7
max_steps = 6
[factors.hand_eye_translation_mm]
range = [0.0, 10.0]
[factors.hand_eye_rotation_deg]
range = [0.0, 5.0]
[factors.pixel_noise_px]
range = [0.0, 0.5]
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("study") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def one_worker(tiny: Path) -> pd.DataFrame:
    study = load(tiny)
    return run_study(base_experiment(study, tiny.parent), study, local_runner(1, renders=True))


def test_the_table_has_a_row_per_run_and_set(one_worker: pd.DataFrame) -> None:
    assert list(one_worker["run"]) == [-1, -1, 0, 0, 1, 1]
    assert list(one_worker["features"]) == ["sp", "pp"] * 3
    assert set(one_worker["outcome"]) == {"max_steps"}
    assert (one_worker["steps"] == 6).all()
    reference = one_worker.iloc[0]  # B1's own calibration error: (3, -2, 4) mm
    assert reference["hand_eye_translation_mm"] == pytest.approx(np.sqrt(29))
    assert reference["pixel_noise_px"] == 0
    drawn = one_worker.iloc[2:]
    assert drawn["pixel_noise_px"].between(0, 0.5).all()
    # the paired runs of a set share their draws
    assert (drawn["hand_eye_rotation_deg"].to_numpy()[::2] == drawn.iloc[1::2][
        "hand_eye_rotation_deg"
    ].to_numpy()).all()  # fmt: skip


def test_two_workers_give_the_same_table(tiny: Path, one_worker: pd.DataFrame) -> None:
    study = load(tiny)
    two = run_study(base_experiment(study, tiny.parent), study, local_runner(2, renders=True))
    pd.testing.assert_frame_equal(two, one_worker)


def test_a_dask_cluster_gives_the_same_table(tiny: Path, one_worker: pd.DataFrame) -> None:
    distributed = pytest.importorskip("distributed")
    from replicate.executor import Scheduler, connect

    study = load(tiny)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        runner = connect(Scheduler(cluster.scheduler_address, 60.0))
        table = run_study(base_experiment(study, tiny.parent), study, runner)
    pd.testing.assert_frame_equal(table, one_worker)


def _study(*args: str, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen(
        [sys.executable, "-m", "replicate", "study", *args, "-w", "1", "-q"],
        cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_resume_after_sigint_gives_the_uninterrupted_table(
    tiny: Path, one_worker: pd.DataFrame, tmp_path: Path
) -> None:
    out = tmp_path / "tiny.parquet"
    partial = tmp_path / "tiny.partial.jsonl"
    first = _study(str(tiny), "--out", str(out), cwd=tmp_path)
    deadline = time.monotonic() + 60
    while (not partial.exists() or len(partial.read_bytes().splitlines()) < 2) and (
        first.poll() is None and time.monotonic() < deadline
    ):
        time.sleep(0.05)
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130, err
    assert not out.exists() and "--resume" in err and err.count("\n") == 1, err  # no warning
    done = len(partial.read_bytes().splitlines()) - 1
    assert 1 <= done < 6
    again = _study(str(tiny), "--out", str(out), cwd=tmp_path)  # without --resume: refused
    assert again.wait(timeout=60) == 2
    resumed = _study(str(tiny), "--out", str(out), "--resume", cwd=tmp_path)
    stdout, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    assert f"\n{6 - done} runs in " in stdout  # the finished runs were not run again
    assert not partial.exists()
    pd.testing.assert_frame_equal(pd.read_parquet(out), one_worker)
    assert main(["study", "--summary", str(out)]) == 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("[factors.hand_eye_skew_deg]\nrange = [0.0, 1.0]", "unknown factor 'hand_eye_skew_deg'"),
        ("[factors.initial_rotation_deg]\nrange = [-5.0, 1.0]", "0 <= low <= high <= 90"),
        ("[factors.initial_translation_mm]\nrange = [5.0, 1.0]", "0 <= low <= high <= 500"),
        ("n0", "n must be an integer in [1, 100000], got 0"),
        ("colour = 1", "unknown key 'colour'"),
    ],
)
def test_bad_study_files_are_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: str, message: str
) -> None:
    text = TINY.replace("n = 2", "n = 0") if change == "n0" else TINY + change + "\n"
    if change == "colour = 1":
        text = change + "\n" + TINY
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out.parquet"
    assert main(["study", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert list(tmp_path.iterdir()) == [path]


def test_bad_options_are_refused(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "out.parquet")
    assert main(["study", str(tiny), "--n", "0", "--out", out]) == 2
    assert main(["study", str(tiny), "--out", str(tmp_path / "out.csv")]) == 2
    assert main(["study", str(tiny), "--workers", "1", "--scheduler", "tcp://h:1"]) == 2
    assert capsys.readouterr().err.count("\n") == 3
    assert not list(tmp_path.iterdir())


def test_draws_depend_on_the_seed_and_run_alone(tiny: Path) -> None:
    study = load(tiny)
    a, b = draw(study, 1), draw(study.with_options(5, None), 1)  # another --n: the same run 1
    assert a.values == b.values and a.noise_seed == b.noise_seed
    for name, direction in a.directions.items():
        np.testing.assert_array_equal(direction, b.directions[name])
        assert np.linalg.norm(direction) == pytest.approx(1.0)
    assert draw(study.with_options(None, 8), 1).values != a.values


def test_the_variant_carries_the_drawn_errors(tiny: Path) -> None:
    study = load(tiny)
    exp = base_experiment(study, tiny.parent)
    d = draw(study, 0)
    v = variant(exp, study, d, keep_images=False)
    config = v.platform_config
    cMc_hat = inverse(config.true_eMc.M) @ config.believed_eMc.M
    assert np.linalg.norm(cMc_hat[:3, 3]) * 1e3 == pytest.approx(
        d.values["hand_eye_translation_mm"]
    )
    assert np.degrees(np.linalg.norm(theta_u(cMc_hat[:3, :3]))) == pytest.approx(
        d.values["hand_eye_rotation_deg"]
    )
    assert v.faults.pixel_noise_px == d.values["pixel_noise_px"]
    assert config.image_every == 0 and v.seed == d.noise_seed
    assert v.stop.max_steps == 6


def test_a_desired_depth_error_scales_the_estimated_ranges() -> None:
    p_s = np.array([[0.0, 0.6, 0.8], [0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    exact = DepthModel("desired", 1.0, 0.5).ranges(p_s, None)
    np.testing.assert_array_equal(exact, 0.5 / p_s[:, 2])
    np.testing.assert_allclose(DepthModel("desired", 1.2, 0.5).ranges(p_s, None), 1.2 * exact)


CAMERA = """
name = "camera"
title = "a tiny study of the new factors for the tests"
experiment = "1"
n = 2
seed = 3
max_steps = 6
reference = false
map = ["gain", "latency_steps"]
[factors.focal_error]
range = [-0.1, 0.1]
[factors.principal_point_px]
range = [0.0, 20.0]
[factors.latency_steps]
range = [0, 3]
[factors.gain]
distribution = "loguniform"
range = [0.5, 4.0]
"""


FISHEYE = """
name = "fisheye"
title = "the fish-eye's model errors, for the tests"
experiment = "5"
n = 2
seed = 3
[factors.focal_error]
range = [-0.1, 0.1]
[factors.xi_m_error]
range = [-0.2, 0.2]
"""


def _file(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _changes(a: Experiment, b: Experiment) -> dict[str, Any]:
    """The top-level keys of two experiments' logged JSON whose values differ, with b's."""
    ja, jb = json.loads(a.to_json()), json.loads(b.to_json())
    return {k: jb.get(k) for k in ja.keys() | jb.keys() if ja.get(k) != jb.get(k)}


def _alone(d: Draw, name: str) -> Draw:
    """The draw ``d`` with factor ``name`` alone."""
    directions = {k: v for k, v in d.directions.items() if k == name}
    return Draw({name: d.values[name]}, directions, d.noise_seed)


CALIBRATION = ("fu", "fv", "u0", "v0", "xi_m")


@pytest.mark.parametrize(
    ("study_text", "name", "keys"),
    [
        (CAMERA, "focal_error", {"fu", "fv"}),
        (CAMERA, "principal_point_px", {"u0", "v0"}),
        (FISHEYE, "xi_m_error", {"xi_m"}),
        (FISHEYE, "focal_error", {"fu", "fv"}),
    ],
)
def test_a_camera_factor_changes_the_believed_camera_alone(
    tmp_path: Path, study_text: str, name: str, keys: set[str]
) -> None:
    study = load(_file(tmp_path, study_text))
    exp = base_experiment(study, tmp_path)
    d = draw(study, 1)
    none = variant(exp, study, Draw({}, {}, d.noise_seed), keep_images=False)
    v = variant(exp, study, _alone(d, name), keep_images=False)
    assert set(_changes(none, v)) == {"believed_camera"}
    assert v.camera == exp.camera  # the true camera renders, unchanged
    believed, true = v.believed_camera, exp.camera
    assert {k for k in CALIBRATION if getattr(believed, k) != getattr(true, k)} == keys
    assert (believed.width, believed.height) == (true.width, true.height)
    value = d.values[name]
    if name == "focal_error":
        assert believed.fu == pytest.approx(true.fu * (1 + value), rel=1e-15)
        assert believed.fv == pytest.approx(true.fv * (1 + value), rel=1e-15)
    if name == "principal_point_px":
        offset = np.array([believed.u0 - true.u0, believed.v0 - true.v0])
        assert np.linalg.norm(offset) == pytest.approx(value, rel=1e-12)
        np.testing.assert_allclose(offset / value, d.directions[name], rtol=1e-12)
    if name == "xi_m_error":
        assert believed.xi_m == pytest.approx(1.71 + value, rel=1e-15)


def test_the_lens_factor_distorts_the_true_camera_the_controller_keeps_its_belief(
    tmp_path: Path,
) -> None:
    study = load(
        _file(
            tmp_path,
            CAMERA.replace("[factors.gain]", "[factors.k1]\nrange = [-0.1, 0.1]\n[factors.gain]"),
        )
    )
    exp = base_experiment(study, tmp_path)
    d = draw(study, 1)
    none = variant(exp, study, Draw({}, {}, d.noise_seed), keep_images=False)
    v = variant(exp, study, _alone(d, "k1"), keep_images=False)
    assert set(_changes(none, v)) == {"camera", "believed_camera"}
    assert v.camera.k1 == d.values["k1"] != 0.0
    assert v.believed_camera == exp.camera  # uncorrected: believed k1 = 0, as the base's
    assert replace(v.camera, k1=0.0) == exp.camera  # nothing else of the lens changes
    fisheye = load(_file(tmp_path, FISHEYE + "[factors.k1]\nrange = [-0.1, 0.1]\n"))
    with pytest.raises(ExperimentError, match="B5 has a unified camera, which has no k1"):
        base_experiment(fisheye, tmp_path)


def test_latency_and_gain_change_their_keys_alone(tmp_path: Path) -> None:
    study = load(_file(tmp_path, CAMERA))
    exp = base_experiment(study, tmp_path)
    d = draw(study, 0)
    none = variant(exp, study, Draw({}, {}, d.noise_seed), keep_images=False)
    latency = variant(exp, study, _alone(d, "latency_steps"), keep_images=False)
    assert _changes(none, latency) == {"sensing": {"latency_steps": d.values["latency_steps"]}}
    gain = variant(exp, study, _alone(d, "gain"), keep_images=False)
    control = json.loads(none.to_json())["control"]
    assert _changes(none, gain) == {"control": {**control, "gain": d.values["gain"]}}


def test_the_reference_row_reads_the_base_belief(tmp_path: Path) -> None:
    study = load(_file(tmp_path, CAMERA))
    exp = base_experiment(study, tmp_path)
    assert base_factors(exp, study) == {
        "focal_error": 0.0, "principal_point_px": 0.0, "latency_steps": 0.0, "gain": 1.0
    }  # fmt: skip
    believed = replace(exp.camera, fu=660.0, fv=660.0, u0=exp.camera.u0 + 3, v0=exp.camera.v0 - 4)
    values = base_factors(replace(exp, believed_camera=believed), study)
    assert values["focal_error"] == pytest.approx(0.1) and values["principal_point_px"] == 5.0


def test_camera_draws_are_deterministic_and_bounded(tmp_path: Path) -> None:
    study = load(_file(tmp_path, CAMERA))
    runs = [draw(study, r) for r in range(200)]
    again = draw(study.with_options(3, None), 150)
    assert again.values == runs[150].values
    np.testing.assert_array_equal(
        again.directions["principal_point_px"], runs[150].directions["principal_point_px"]
    )
    latency = {r.values["latency_steps"] for r in runs}
    assert latency == {0.0, 1.0, 2.0, 3.0}  # integers, each end drawn
    gains = np.array([r.values["gain"] for r in runs])
    assert gains.min() >= 0.5 and gains.max() <= 4.0
    # log-uniform: as many below sqrt(0.5 * 4) as above, within 4 sigma of 100
    assert abs((gains < np.sqrt(2.0)).sum() - 100) < 4 * np.sqrt(50)
    # a factor's draws depend on nothing but the seed and the run: not on the other factors
    text = CAMERA.replace("[factors.latency_steps]\nrange = [0, 3]\n", "")
    alone = load(_file(tmp_path, text.replace('map = ["gain", "latency_steps"]\n', "")))
    assert [f.name for f in alone.factors] == ["focal_error", "principal_point_px", "gain"]
    assert draw(alone, 7).values["gain"] == runs[7].values["gain"]
    assert draw(study.with_options(None, 4), 7).values != runs[7].values


@pytest.fixture(scope="module")
def camera_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[pd.DataFrame, Path]:
    folder = tmp_path_factory.mktemp("camera")
    study = load(_file(folder, CAMERA))
    logs = folder / "logs"
    logs.mkdir()
    exp = base_experiment(study, folder)
    return run_study(exp, study, local_runner(1, renders=True), logs=logs), logs


def test_the_runs_believe_the_drawn_camera(camera_runs: tuple[pd.DataFrame, Path]) -> None:
    from replicate.analysis.load import load_log

    table, logs = camera_runs
    assert set(table["outcome"]) == {"max_steps"} and len(table) == 4
    for row in table.itertuples():
        log = load_log(logs / f"run-{row.run:05d}-{row.features}.mcap")
        true, believed = log.description.camera, log.experiment["believed_camera"]
        assert true == {**true, "fu": 600.0, "fv": 600.0, "u0": 320.0, "v0": 240.0}
        assert log.experiment["camera"] == {k: v for k, v in true.items() if k != "model"}
        assert believed["fu"] == pytest.approx(600.0 * (1 + row.focal_error), rel=1e-15)
        assert believed["fv"] == believed["fu"]
        offset = np.hypot(believed["u0"] - 320.0, believed["v0"] - 240.0)
        assert offset == pytest.approx(row.principal_point_px, rel=1e-12)
        assert log.experiment["sensing"]["latency_steps"] == row.latency_steps
        assert log.experiment["control"]["gain"] == row.gain


def test_two_workers_give_the_same_table_of_the_new_factors(
    tmp_path: Path, camera_runs: tuple[pd.DataFrame, Path]
) -> None:
    study = load(_file(tmp_path, CAMERA))
    logs = tmp_path / "logs"
    logs.mkdir()
    exp = base_experiment(study, tmp_path)
    two = run_study(exp, study, local_runner(2, renders=True), logs=logs)
    pd.testing.assert_frame_equal(two, camera_runs[0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[factors.gain]", "[factors.xi_m_error]\nrange = [-0.1, 0.1]\n[factors.gain]"),
         "factors.xi_m_error: B1 has a perspective camera, which has no xi_m"),
        (("range = [0, 3]", "range = [0, 2.5]"), "factors.latency_steps.range: expected integers"),
        (("[factors.gain]", "[factors.k1]\nrange = [-0.9, 0.0]\n[factors.gain]"),
         "factors.k1: a true k1 of -0.9: "),
        (("range = [0.5, 4.0]", "range = [0.0, 4.0]"), "expected 0 < low <= high <= 1000"),
        (("range = [-0.1, 0.1]", "range = [-0.6, 0.1]"), "expected -0.5 <= low <= high <= 0.5"),
        (("map = [\"gain\", \"latency_steps\"]", "map = [\"gain\", \"depth_scale\"]"),
         "map: expected two different factors of the study's [factors]"),
    ],
)  # fmt: skip
def test_a_factor_that_cannot_apply_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: tuple[str, str], message: str
) -> None:
    path = _file(tmp_path, CAMERA.replace(*change))
    out = tmp_path / "out.parquet"
    assert main(["study", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert list(tmp_path.iterdir()) == [path]


def test_a_table_with_a_map_reads_back_and_draws(
    tmp_path: Path, camera_runs: tuple[pd.DataFrame, Path]
) -> None:
    from replicate import study_plots, study_report

    study = load(_file(tmp_path, CAMERA))
    exp = base_experiment(study, tmp_path)
    out = tmp_path / "camera.parquet"
    study_report.write_table(camera_runs[0], out, study, exp)
    df, again, name = study_report.read_table(out)
    assert again == study and name == "B1"
    assert "map" not in json.loads(replace(study, map=None).to_json())  # older tables' bytes
    text = study_report.summary(df, again, name)
    assert "s_sp: % within 1 mm and 0.1 deg / runs, by gain and latency_steps" in text
    cells = study_report.grid(df, again, "sp")
    assert list(cells.columns) == ["0", "1", "2", "3"]  # one bin per latency step
    assert sum(int(c.split("/")[1]) for c in cells.to_numpy().ravel()) == study.n
    study_plots.plot(df, again, name, tmp_path / "camera.png")
    assert (tmp_path / "camera.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
