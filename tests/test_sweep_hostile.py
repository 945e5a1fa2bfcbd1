"""``replicate sweep`` against what goes wrong: outputs that must not or cannot be written,
the experiment files ``run`` refuses, schedulers that do not answer or have no worker, and
SIGINT / SIGTERM / SIGKILL during a sweep (docs/faults.md, "Sweeps")."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import psutil
import pytest
from helpers import assert_usage_error
from test_cli import BAD_FILES
from test_sweep import sweep_in_process

from replicate.cli import main
from replicate.errors import UsageError
from replicate.executor import Scheduler, connect
from replicate.experiments import EXPERIMENTS_DIR, load
from replicate.files import MAX_FILE_BYTES
from replicate.sweep import Sweep, Task, run_task, sample_poses
from replicate.sweep_report import partial_path, plot_path, read_parameters

STOP_S = 2.0  # a signalled sweep ends within this


# ---- outputs -------------------------------------------------------------------------------


def foreign(path: Path) -> bytes:
    """A file that is not this tool's output, at ``path``; its contents."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"someone else's work\n")
    return path.read_bytes()


OUTPUTS = {
    "a foreign table": (lambda d: foreign(d / "s.parquet"), "s.parquet", "is not an output"),
    "a foreign PNG beside": (lambda d: foreign(d / "s.png"), "s.parquet", "s.png: it exists"),
    "a foreign partial table": (
        lambda d: foreign(d / "s.partial.parquet"), "s.parquet", "s.partial.parquet: it exists",
    ),
    "a directory": (lambda d: (d / "s.parquet").mkdir(), "s.parquet", "it is a directory"),
    "a parent that is a file": (lambda d: foreign(d / "f"), "f/s.parquet", "is not a directory"),
    "a symbolic-link loop": (
        lambda d: (d / "s.parquet").symlink_to(d / "s.parquet"), "s.parquet", "not a regular",
    ),
    "a name too long": (lambda d: None, "x" * 250 + ".parquet", "too long"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(OUTPUTS))
def test_an_output_that_must_not_be_written_is_refused_before_the_run(
    tmp_path, monkeypatch, capsys, case
):
    make, out, message = OUTPUTS[case]
    make(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    monkeypatch.chdir(tmp_path)
    assert_usage_error(sweep_in_process(capsys, "A1", "--n", "5", "-q", "-o", out), message)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes read-only files")
def test_a_read_only_table_or_folder_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ro").mkdir(mode=0o555)
    result = sweep_in_process(capsys, "A1", "-q", "-o", "ro/s.parquet")
    assert_usage_error(result, "ro is not writable")


def test_the_experiment_file_is_never_overwritten_even_with_force(tmp_path, capsys):
    experiment = tmp_path / "mine.parquet"  # a TOML file, whatever its name
    experiment.write_text((EXPERIMENTS_DIR / "A1.toml").read_text())
    before = experiment.read_bytes()
    for force in ([], ["--force"]):
        result = sweep_in_process(capsys, str(experiment), "-q", "-o", str(experiment), *force)
        assert_usage_error(result, "it is this sweep's experiment file")
    assert experiment.read_bytes() == before


def test_own_outputs_are_replaced_and_foreign_ones_only_with_force(fast, tmp_path, capsys):
    out = tmp_path / "s.parquet"
    foreign(plot_path(out))
    args = [str(fast), "--n", "4", "--chunk", "2", "-w", "1", "-q", "-o", str(out)]
    assert_usage_error(sweep_in_process(capsys, *args), "s.png: it exists")
    assert sweep_in_process(capsys, *args, "--force").returncode == 0
    assert plot_path(out).read_bytes().startswith(b"\x89PNG")
    assert sweep_in_process(capsys, *args, "--seed", "1").returncode == 0  # ours: replaced
    assert read_parameters(out)["seed"] == 1 and not read_parameters(out)["partial"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.parquet", "s.png"]  # no .tmp


# ---- experiment files ----------------------------------------------------------------------


def hostile_files() -> dict[str, str | bytes]:
    a1 = (EXPERIMENTS_DIR / "A1.toml").read_text()
    return {
        **{case: text for case, (text, _) in BAD_FILES.items()},
        "gain not a number": a1.replace("gain = 1.0", "gain = nan"),
        "gain infinite": a1.replace("gain = 1.0", "gain = inf"),
        "huge": a1 + "#" * MAX_FILE_BYTES,
        "nested deeply": a1 + "x = " + "[" * 5000 + "]" * 5000 + "\n",
        "not UTF-8": b"\xff\xfe" + a1.encode(),
    }


@pytest.mark.parametrize("case", sorted(hostile_files()))
def test_sweep_refuses_the_experiment_files_run_refuses_in_the_same_words(
    tmp_path, monkeypatch, capsys, case
):
    """Both commands read experiments with replicate.experiments.resolve (load, parse)."""
    contents = hostile_files()[case]
    path = tmp_path / "bad.toml"
    (path.write_bytes if isinstance(contents, bytes) else path.write_text)(contents)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["run", str(path), "-q"]) == 2
    refused_by_run = capsys.readouterr().err
    result = sweep_in_process(capsys, str(path), "-q")
    assert_usage_error(result, refused_by_run.strip())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# ---- schedulers ----------------------------------------------------------------------------


@contextmanager
def server(answer: bytes | None, accepted: threading.Event | None = None) -> Iterator[str]:
    """A TCP server on 127.0.0.1 that accepts up to 8 connections (setting ``accepted``)
    and keeps silent (None) or writes ``answer`` and hangs up; its tcp:// address."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(0.1)
    done, accepted = threading.Event(), accepted or threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        while not done.is_set() and len(held) < 8:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            accepted.set()
            if answer is None:
                held.append(conn)
            else:
                conn.sendall(answer)
                conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    finally:
        done.set()
        thread.join(5)
        for conn in held:
            conn.close()
        listener.close()


def test_a_port_that_accepts_and_never_answers_times_out_in_one_line(capsys):
    with server(None) as address:
        start = time.perf_counter()
        with pytest.raises(UsageError, match=r"did not answer within 1 s.*--connect-timeout"):
            connect(Scheduler(address, 1.0))
        assert time.perf_counter() - start < 3.0
        result = sweep_in_process(capsys, "A1", "-q", "--scheduler", address, "--connect-timeout",
                                  "0.5")  # fmt: skip
        assert_usage_error(result, "did not answer within 0.5 s")


def test_ctrl_c_while_connecting_ends_at_once(start, tmp_path):
    accepted = threading.Event()
    with server(None, accepted) as address:
        sweeping = start("A1", "-q", "--scheduler", address, "--connect-timeout", "60")
        assert accepted.wait(60)
        code, elapsed, last = sweeping.signal(signal.SIGINT, True)
    assert code == 130 and elapsed < STOP_S, last
    assert last == "replicate: interrupted while connecting to the scheduler: nothing run"
    assert list(tmp_path.iterdir()) == []


def test_a_port_that_hangs_up_is_unreachable():
    with server(b"") as address, pytest.raises(UsageError, match="closed the connection"):
        connect(Scheduler(address, 2.0))


def test_a_scheduler_without_a_worker_is_one_line(capsys):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, dashboard_address=":0", protocol="tcp", host="127.0.0.1"
    ) as cluster:
        start = time.perf_counter()
        result = sweep_in_process(capsys, "A1", "-q", "--scheduler", cluster.scheduler_address,
                                  "--connect-timeout", "1")  # fmt: skip
        assert_usage_error(result, "has no worker (none joined within 1 s")
        assert time.perf_counter() - start < 4.0


def test_without_dask_installed_scheduler_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(UsageError, match=r"needs dask.distributed: pip install .*\[cluster\]"):
        connect(Scheduler("tcp://127.0.0.1:9"))


@pytest.mark.parametrize(
    ("address", "host_port"),
    [
        ("tcp://10.0.0.1:8786", ("10.0.0.1", 8786)),
        ("10.0.0.1:1234", ("10.0.0.1", 1234)),
        ("scheduler", ("scheduler", 8786)),
        ("tcp://[::1]:8786", ("::1", 8786)),
    ],
)
def test_scheduler_addresses(address, host_port):
    assert Scheduler(address).host_port() == host_port


@pytest.mark.parametrize(
    "address", ["", "tcp://", "tcp://h:0", "tcp://h:x", "h:70000", "tcp://h/path", "inproc://x"]
)
def test_bad_scheduler_addresses_are_refused(address):
    with pytest.raises(UsageError, match="tcp://HOST:PORT"):
        Scheduler(address)


# ---- signals -------------------------------------------------------------------------------


class Sweeping:
    """``replicate sweep ARGS`` started in a session of its own (its process group), its
    progress bar on a pseudo-terminal (120 columns: tqdm draws nothing in 0), its output on
    pipes."""

    def __init__(self, *args: str, cwd: Path) -> None:
        master, terminal = pty.openpty()
        fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "replicate.cli", "sweep", *args],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=terminal, cwd=cwd,
            start_new_session=True,
        )  # fmt: skip
        os.close(terminal)
        self.master, self.shown = master, ""

    def read(self, seconds: float) -> None:
        """What the terminal shows for ``seconds`` more (or until it closes)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            if not select.select([self.master], [], [], left)[0]:
                return
            try:
                self.shown += os.read(self.master, 65536).decode(errors="replace")
            except OSError:  # the terminal's last holder closed it
                return

    def wait_for_runs(self, timeout: float = 60.0) -> None:
        """Until the bar counts a finished chunk."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            self.read(0.1)
            if any(int(done) > 0 for done in re.findall(r"(\d+)/\d+ \[", self.shown)):
                return
        pytest.fail(f"no chunk finished within {timeout} s: {self.shown[-500:]}")

    def workers(self, expected: int, timeout: float = 60.0) -> list[psutil.Process]:
        """Its child processes, once there are ``expected`` of them."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            children = psutil.Process(self.proc.pid).children(recursive=True)
            if len(children) >= expected:
                return children
            time.sleep(0.05)
        pytest.fail(f"{expected} workers did not start within {timeout} s")

    def signal(self, signum: int, group: bool) -> tuple[int, float, str]:
        """Sends ``signum`` to the process (or its whole group, as a terminal's Ctrl-C
        does); its exit code, the seconds it took to exit, and its last words."""
        start = time.perf_counter()
        (os.killpg if group else os.kill)(self.proc.pid, signum)
        code = self.proc.wait(timeout=30)
        elapsed = time.perf_counter() - start
        self.proc.communicate(timeout=5)  # no orphan holds its stdout open
        self.read(0.5)
        os.close(self.master)
        return code, elapsed, self.shown.strip().splitlines()[-1] if self.shown.strip() else ""


@pytest.fixture
def start(tmp_path) -> Iterator[Callable[..., Sweeping]]:
    """Starts ``replicate sweep ARGS`` in tmp_path; a sweep still running when the test
    ends (it failed) is killed with its workers (its process group)."""
    started: list[Sweeping] = []

    def start(*args: str) -> Sweeping:
        started.append(Sweeping(*args, cwd=tmp_path))
        return started[-1]

    yield start
    for sweeping in started:
        if sweeping.proc.poll() is None:
            os.killpg(sweeping.proc.pid, signal.SIGKILL)
            sweeping.proc.wait()


def alive(processes: list[psutil.Process], timeout: float = STOP_S) -> list[int]:
    """The ``processes`` still running (zombies are not) after up to ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        running = []
        for p in processes:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    running.append(p.pid)
            except psutil.NoSuchProcess:
                pass
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(0.05)


N, CHUNK = 100_000, 100


def long_sweep(fast: Path) -> list[str]:
    """A sweep of far more runs than a test lets finish, in small chunks."""
    return [str(fast), "--n", str(N), "--chunk", str(CHUNK)]


def check_partial(out: Path, fast: Path, reason: str) -> None:
    """The partial table: marked so, every run it holds from a finished chunk, and those
    runs what an uninterrupted sweep computes for them."""
    import pandas as pd

    path = partial_path(out)
    df = pd.read_parquet(path)
    meta = read_parameters(path)
    assert meta["partial"] and meta["interrupted"] == reason and meta["n"] == N
    assert 0 < len(df) < 2 * N and len(df) % CHUNK == 0
    first = df.iloc[0]
    start = int(first["run"])
    chunk = df[(df["features"] == first["features"]) & (df["run"] < start + CHUNK)]
    assert list(chunk["run"]) == list(range(start, start + CHUNK))
    t, tu = sample_poses(Sweep(N, 0, 90.0, 0.5, chunk=CHUNK))
    again = run_task(load(fast), 180.0, Task(first["features"], start, start + CHUNK),
                     t[start : start + CHUNK], tu[start : start + CHUNK])  # fmt: skip
    assert list(chunk["outcome"]) == list(again["outcome"])
    assert np.array_equal(chunk["steps"], again["steps"])
    assert not out.exists() and not plot_path(out).exists()


@pytest.mark.parametrize(
    ("name", "group", "workers"),
    [
        ("SIGINT", True, 2),  # Ctrl-C at a terminal: the whole process group
        ("SIGTERM", False, 2),  # kill PID: the parent alone, its workers must not outlive it
        ("SIGTERM", True, 2),  # the workers die first, the parent must still keep its runs
        ("SIGINT", False, 1),  # one worker
    ],
)
def test_a_signal_stops_the_sweep_keeps_the_runs_done_and_leaves_no_process(
    start, fast, tmp_path, name, group, workers
):
    out = tmp_path / "s.parquet"
    sweeping = start(*long_sweep(fast), "-w", str(workers), "-o", str(out))
    sweeping.wait_for_runs()
    children = sweeping.workers(workers)
    signum = getattr(signal, name)
    code, elapsed, last = sweeping.signal(signum, group)
    assert code == 128 + signum, last
    assert elapsed < STOP_S
    assert alive(children) == []
    assert f"{name} received: stopped after" in last and "marked partial" in last
    check_partial(out, fast, f"{name} received")


def test_a_signal_before_any_chunk_finished_writes_nothing_and_says_so(start, tmp_path):
    out = tmp_path / "s.parquet"
    sweeping = start("A1", "--n", "5000", "--chunk", "5000", "-w", "2", "-o", str(out))
    children = sweeping.workers(2)
    sweeping.read(0.3)
    code, elapsed, last = sweeping.signal(signal.SIGINT, True)
    assert code == 130 and elapsed < STOP_S, last
    assert "SIGINT received before any chunk finished: nothing written" in last
    assert alive(children) == [] and list(tmp_path.iterdir()) == []


@pytest.mark.skipif(sys.platform != "linux", reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_die_with_a_parent_killed_outright(start, fast, tmp_path):
    sweeping = start(*long_sweep(fast), "-w", "2", "-o", str(tmp_path / "s.parquet"))
    children = sweeping.workers(2)
    code, _, _ = sweeping.signal(signal.SIGKILL, False)
    assert code == -signal.SIGKILL
    assert alive(children) == []


def test_a_signal_stops_a_sweep_on_dask(start, fast, tmp_path):
    from distributed import LocalCluster

    out = tmp_path / "s.parquet"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0",
        protocol="tcp", host="127.0.0.1",
    ) as cluster:  # fmt: skip
        sweeping = start(
            *long_sweep(fast), "--scheduler", cluster.scheduler_address, "-o", str(out)
        )
        sweeping.wait_for_runs()
        code, elapsed, last = sweeping.signal(signal.SIGINT, True)
    assert code == 130 and elapsed < STOP_S, last
    check_partial(out, fast, "SIGINT received")
