"""The report over every shipped experiment (from the session's runs, shared with the other
tests), every figure type rendered, the report's own runs, and the claims' bounds."""

from __future__ import annotations

import base64
import html
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from helpers import replicate
from synthetic import CAMERA, perspective, synthetic_log, unit_vectors

from replicate.analysis import load_logs, plots, table
from replicate.analysis.claims.base import Evidence, Run, check
from replicate.analysis.claims.outcome import Converges, OtherMinimum
from replicate.analysis.load import read_messages
from replicate.analysis.plan import planned_runs
from replicate.analysis.report import Section, report_html
from replicate.claims import CLAIMS
from replicate.cli import main
from replicate.experiments import EXPERIMENTS_DIR, available, load, resolve
from replicate.log import RunDescription

EXPERIMENTS = [load(p) for p in available()]


@pytest.fixture(scope="session")
def all_logs(shipped_runs) -> Path:
    """The folder holding <name>-<features>.mcap of every shipped experiment's runs."""
    folders = {
        shipped_runs(exp.name, run.features, run.variant)[1].parent
        for exp in EXPERIMENTS
        for run in planned_runs(exp, Path())
    }
    assert len(folders) == 1
    return folders.pop()


@pytest.fixture(scope="session")
def report(all_logs, tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("report") / "report.html"
    assert main(["report", "--from-logs", str(all_logs), "--out", str(out), "-q"]) == 0
    return out.read_text()


def sections(page: str) -> dict[str, str]:
    return dict(re.findall(r'<section id="(\w+)">(.*?)</section>', page, re.S))


def decoded_pngs(page: str) -> list:
    return [
        matplotlib.image.imread(io.BytesIO(base64.b64decode(data)), format="png")
        for data in re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    ]


def test_report_has_every_experiment_with_its_table_claims_and_figures(report):
    found = sections(report)
    assert list(found) == [exp.name for exp in EXPERIMENTS]
    for exp in EXPERIMENTS:
        body = found[exp.name]
        assert html.escape(exp.paper.reports) in body  # what the paper reports
        for features in exp.features:  # its measured row
            assert re.search(rf"<td>{exp.name}</td>\s*<td>{features}</td>", body), exp.name
        for features, names in exp.paper.claims.items():
            for name in names:
                assert f"<td>s_{features}</td><td>{name}</td>" in body, (exp.name, name)
        (figure,) = decoded_pngs(body)
        height, width, _ = figure.shape
        assert width >= 400 * len(exp.features) and height > 1000
        assert figure.std() > 0.05  # not a blank image
    assert 'src="http' not in report and "<script" not in report  # self-contained


def test_report_states_a_verdict_for_every_claim(report):
    verdicts = re.findall(r'<td class="(pass|fail|none)">', report)
    claims = sum(len(n) for exp in EXPERIMENTS for n in exp.paper.claims.values())
    assert len(verdicts) == 2 * claims  # the summary table and the sections
    assert "none" not in verdicts  # every shipped claim has a check


def claim_row(page: str, experiment: str, features: str, name: str) -> tuple[str, str]:
    """(measured, verdict) of a claim in an experiment's section of the page."""
    body = sections(page)[experiment]
    found = re.search(rf"<td>s_{features}</td><td>{name}</td><td>[^<]*</td><td>([^<]*)</td>"
                      r'<td class="(\w+)">', body)  # fmt: skip
    assert found, (experiment, features, name)
    return html.unescape(found.group(1)), found.group(2)


def test_the_claim_table_matches_the_logs(report, all_logs):
    """Claims' figures recomputed from the logs' raw messages, without the analysis: A1's
    largest translational velocity, A6's first cond(L_v), B1's final pose error, B2's
    largest image-path deviation (the distance of each pixel to its path's chord)."""
    servo = read_messages(all_logs / "A1-sp.mcap", "/servo")
    v = max(float(np.linalg.norm(m["v"][:3])) for m in servo)
    measured, verdict = claim_row(report, "A1", "sp", "rotation_only")
    assert measured == f"max |v| = {v:.3g} m/s" and verdict == ("pass" if v < 1e-9 else "fail")
    cond = read_messages(all_logs / "A6-sp.mcap", "/servo")[0]["cond_Lv"]
    assert claim_row(report, "A6", "sp", "cond_at_start") == (
        f"cond(L_v) = {cond:.4g} at step 0",
        "pass" if abs(cond / 70 - 1) <= 0.2 else "fail",
    )
    last = read_messages(all_logs / "B1-sp.mcap", "/camera_pose")[-1]
    mm, deg = 1e3 * np.linalg.norm(last["translation"]), np.degrees(np.linalg.norm(last["theta_u"]))
    measured, _ = claim_row(report, "B1", "sp", "converges")
    assert measured.endswith(f"{mm:.4g} mm, {deg:.4g} deg from c*")
    pixels = np.array([m["pixels"] for m in read_messages(all_logs / "B2-sp.mcap", "/points")])
    worst = 0.0
    for path in pixels.transpose(1, 0, 2):  # each point's pixels: their distance to the chord
        a, ab = path[0], path[-1] - path[0]
        along = np.clip((path - a) @ ab / (ab @ ab), 0.0, 1.0)
        worst = max(worst, float(np.linalg.norm(path - a - along[:, None] * ab, axis=1).max()))
    measured, _ = claim_row(report, "B2", "sp", "straight_image_paths")
    assert measured.startswith(f"{worst:.2f} px")


def test_report_runs_the_experiments_it_is_given(tmp_path):
    out = tmp_path / "r.html"
    result = subprocess.run(
        [sys.executable, "-m", "replicate.cli", "report", "A4", "--log-dir", str(tmp_path),
         "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "A4-sp.mcap").is_file() and (tmp_path / "A4-pp.mcap").is_file()
    assert list(sections(out.read_text())) == ["A4"]


def test_report_says_other_minimum_for_a2_and_a6_with_s_pp(report):
    """Their outcome in the tables of all runs and of the sections, and the claim passing
    on it; s_sp converges."""
    found = sections(report)
    for name in ("A2", "A6"):
        for where in (report.split("<h2>All claims</h2>")[0], found[name]):
            assert re.search(rf"<td>{name}</td>\s*<td>pp</td>\s*<td>\w+</td>\s*"
                             r"<td>other_minimum</td>", where), name  # fmt: skip
            assert re.search(rf"<td>{name}</td>\s*<td>sp</td>\s*<td>\w+</td>\s*"
                             r"<td>converged</td>", where), name  # fmt: skip
        claim = re.search(r"<td>s_pp</td><td>other_minimum</td>.*?<td>([^<]*)</td>"
                          r'<td class="(\w+)">', found[name])  # fmt: skip
        assert claim.group(1).startswith("other_minimum, ") and claim.group(2) == "pass"


def test_report_of_a_nine_feature_and_a_seven_joint_log(tmp_path):
    """Synthetic logs (tests/synthetic.py) of sets the paper never ran: their rows, their
    claims and their figures, with nothing special about them."""
    us = RunDescription("us", tuple(f"ps{i}{a}" for i in range(3) for a in "xyz"), 3, (), CAMERA)
    panda = RunDescription("pp", tuple(f"{a}{i}" for i in range(4) for a in "xy"), 4,
                           tuple(f"panda_joint{i}" for i in range(1, 8)), CAMERA)  # fmt: skip
    logs = load_logs([
        synthetic_log(tmp_path / "S-us.mcap", us, unit_vectors),
        synthetic_log(tmp_path / "S-pp.mcap", panda, perspective, (0.3, 0, 0), cond_Lv=True),
    ])  # fmt: skip
    a2 = resolve("A2")
    claims = {"us": {"converges": Converges()}, "pp": {"other_minimum": OtherMinimum()}}
    exp = replace(a2, name="S", title="synthetic", paper=replace(a2.paper, claims=claims))
    page = report_html([Section(exp, logs, table(logs))])
    body = sections(page)["S"]
    assert re.search(r"<td>S</td>\s*<td>us</td>\s*<td>perspective</td>\s*<td>converged</td>",
                     body)  # fmt: skip
    assert re.search(r"<td>S</td>\s*<td>pp</td>\s*<td>perspective</td>\s*"
                     r"<td>other_minimum</td>", body)  # fmt: skip
    assert re.findall(r'<td class="(pass|fail|none)">', body) == ["pass", "pass"]
    (figure,) = decoded_pngs(body)
    assert figure.shape[1] >= 800 and figure.std() > 0.05


def test_report_from_a_folder_without_the_logs_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", "A2", "--from-logs", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "A2-sp.mcap, A2-pp.mcap" in err
    assert not out.exists()


def test_report_from_logs_reports_what_is_there_and_names_what_is_missing(
    shipped_runs, tmp_path, capsys
):
    """A4's two logs and A2's s_sp: their sections; A2's s_pp, A1 and B1 named in one line
    on stderr and at the top of the page, which says it is partial."""
    for name, features in [("A4", "sp"), ("A4", "pp"), ("A2", "sp")]:
        shutil.copy(shipped_runs(name, features)[1], tmp_path)
    out = tmp_path / "r.html"
    args = ["report", "A4", "A2", "A1", "B1", "--from-logs", str(tmp_path), "-o", str(out), "-q"]
    assert main(args) == 0
    (line,) = capsys.readouterr().err.strip().splitlines()
    missing = (
        "A2-pp.mcap, A1-sp.mcap, A1-pp.mcap, B1-sp.mcap, B1-sp-exact_eMc.mcap, B1-sp-realistic.mcap"
    )
    assert f"6 of 9 logs missing from {tmp_path}, not reported: {missing}" in line
    assert f"`replicate report A1 A2 B1 --log-dir {tmp_path}`" in line
    page = out.read_text()
    assert "<b>Partial report</b>: 6 logs were not found" in page and missing in page
    assert list(sections(page)) == ["A4", "A2"] and "<td>s_pp</td>" not in sections(page)["A2"]
    assert main(["report", "A4", "--logs", str(tmp_path), "-o", str(out), "-q"]) == 0  # old name
    assert "Partial report" not in out.read_text()


def short_robot_run(folder: Path, name: str, steps: int) -> str:
    """B4 cut to ``steps`` steps, as a file named ``name``."""
    text = (EXPERIMENTS_DIR / "B4.toml").read_text()
    text = text.replace("max_steps = 750", f"max_steps = {steps}")
    path = folder / f"{name}.toml"
    path.write_text(text.replace('name = "B4"', f'name = "{name}"'))
    return str(path)


def test_report_logs_are_identical_on_one_worker_or_two(tmp_path):
    """The same experiments through `report -w 1` and `-w 2`: byte-identical logs and the
    same page; the progress lines say what was done and how long it took."""
    robot = short_robot_run(tmp_path, "B4short", 15)
    logs, pages = {}, {}
    for workers in ("1", "2"):
        folder, out = tmp_path / f"w{workers}", tmp_path / f"w{workers}.html"
        result = replicate("report", "A4", robot, "-w", workers, "--log-dir", str(folder),
                           "-o", str(out), cwd=tmp_path)  # fmt: skip
        assert result.returncode == 0, result.stderr
        logs[workers] = {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
        pages[workers] = out.read_text().replace(f"{folder}/", "")  # the log folder named
        progress = result.stderr.splitlines()
        assert re.fullmatch(rf"ran 4 runs in [\d.]+ s on {workers} workers?", progress[0])
        assert re.fullmatch(r"read the logs in [\d.]+ s; writing figures and the page \.\.\.",
                            progress[1])  # fmt: skip
        assert re.fullmatch(r"figures and page written in [\d.]+ s", progress[2])
    assert sorted(logs["1"]) == [
        "A4-pp.mcap", "A4-sp.mcap", "B4short-sp-realistic.mcap", "B4short-sp.mcap"
    ]  # fmt: skip
    assert logs["1"] == logs["2"] and pages["1"] == pages["2"]


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie awaiting its reaper does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(stat.parent.name))
        except (OSError, ValueError):
            continue
    return found


@pytest.mark.parametrize(
    ("signum", "workers"),
    [(signal.SIGINT, "2"), (signal.SIGTERM, "2"), (signal.SIGTERM, "1")],
)
def test_a_signal_stops_the_report_at_once_writing_no_page(tmp_path, signum, workers):
    """SIGINT to the process group (Ctrl-C) or SIGTERM to the process while two robot runs
    run: stopped within seconds, exit 130/143, one line, no page, no process left; the
    running runs' logs closed as interrupted, the simulations queued behind them not run."""
    robots = [short_robot_run(tmp_path, name, 400) for name in ("Bx", "By")]
    folder, out = tmp_path / "logs", tmp_path / "r.html"
    proc = subprocess.Popen(
        [sys.executable, "-m", "replicate.cli", "report", *robots, "A1", "A2", "-w", workers,
         "--log-dir", str(folder), "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    started = int(workers)
    deadline = time.monotonic() + 120
    while len(list(folder.glob("*.partial"))) < started:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(1.0)
    workers_pids = children(proc.pid)
    assert len(workers_pids) == (started + 1 if started > 1 else 0)
    sent = time.monotonic()
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - sent < 5
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"{signal.Signals(signum).name} received: report stopped, no page written" in err
    assert not out.exists()
    while any(alive(pid) for pid in workers_pids):  # the workers, multiprocessing's tracker
        assert time.monotonic() - sent < 8, [p for p in workers_pids if alive(p)]
        time.sleep(0.05)
    logs = sorted(folder.iterdir())
    assert [p.name for p in logs] == sorted(["Bx-sp.mcap", "Bx-sp-realistic.mcap"][:started])
    for log in logs:
        assert read_messages(log, "/servo")[-1]["status"] == "interrupted"


@pytest.mark.parametrize(
    ("fmt", "runs"),  # every figure as PNG; the other formats on B5's (a robot run's kinds)
    [("png", [("A2", "sp"), ("A2", "pp"), ("B5", "sp")]), ("svg", [("B5", "sp")]),
     ("pdf", [("B5", "sp")])],
)  # fmt: skip
def test_plot_renders_every_figure_type(shipped_runs, tmp_path, fmt, runs):
    logs = [shipped_runs(name, features)[1] for name, features in runs]
    assert main(["plot", *map(str, logs), "--out", str(tmp_path), "--format", fmt]) == 0
    expected = {f"{log.stem}-{kind}.{fmt}" for log in logs for kind in plots.SINGLE}
    if fmt == "png":
        expected -= {f"A2-pp-cond.{fmt}"}  # s_pp has no L_v block: no cond(L_v) figure
        expected -= {f"A2-{f}-images.{fmt}" for f in ("sp", "pp")}  # no camera: no images
        expected.add(f"A2-comparison.{fmt}")
    assert {p.name for p in tmp_path.iterdir()} == expected
    assert set(plots.FIGURE_KINDS) == {*plots.SINGLE, "comparison"}
    signature = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}[fmt]
    for name in expected:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(signature) and len(data) > 5_000, name  # PNG: 256 colours
    if fmt == "png":
        for kind in ("image", "images"):  # the latter the fish-eye's camera images
            image = matplotlib.image.imread(tmp_path / f"B5-sp-{kind}.png")
            assert image.std() > 0.02


def row(**changes) -> dict:
    base = {
        "outcome": "converged", "final_translation_mm": 0.5, "final_rotation_deg": 0.05,
        "final_e": 1e-7, "max_v_m_s": 1e-3, "image_deviation_px": 3.0,
        "image_deviation_rel": 0.05,
    }  # fmt: skip
    return base | changes


@pytest.mark.parametrize(
    ("name", "changes", "passed"),
    [
        ("converges", {}, True),
        ("converges", {"final_translation_mm": 1.0}, False),
        ("converges", {"outcome": "max_steps"}, False),
        ("rotation_only", {"max_v_m_s": 9e-10}, True),
        ("rotation_only", {"max_v_m_s": 1e-9}, False),
        ("translates", {"max_v_m_s": 0.2}, True),
        ("other_minimum", {"outcome": "other_minimum", "final_translation_mm": 987.0}, True),
        ("other_minimum", {"final_translation_mm": 987.0}, False),  # the outcome decides
        ("other_minimum", {}, False),
        ("small_translation", {}, True),
        ("small_translation", {"max_v_m_s": 0.0}, False),
        ("small_translation", {"max_v_m_s": 0.006}, False),
        ("straight_image_paths", {}, True),
        ("straight_image_paths", {"image_deviation_rel": 0.051}, False),
    ],
)
def test_claim_bounds(name, changes, passed):
    """The row-based claims at their default bounds, on either side of them."""
    spec = CLAIMS[name]()
    ev = Evidence(resolve("A1"), {"sp": Run(None, row(**changes))})
    claim = check(name, spec, ev, "sp")
    assert claim.passed is passed and claim.criterion == spec.criterion()


def test_a_claim_without_its_run_is_not_checked():
    spec = CLAIMS["straighter_path"]()
    ev = Evidence(resolve("A5"), {"sp": Run(None, row(path_ratio=1.0))})
    claim = check("straighter_path", spec, ev, "sp")
    assert claim.passed is None and "needs the run A5-pp" in claim.measured


@pytest.mark.parametrize("args", [["--help"], ["analyze", "--help"], ["plot", "--help"],
                                  ["report", "--help"]])  # fmt: skip
def test_help_lists_the_analysis_commands(args, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert all(c in out for c in ("analyze", "plot", "report")) if args == ["--help"] else out
