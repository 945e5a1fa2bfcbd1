"""Sweeps of the convergence domain: s_sp against s_pp from many initial poses.

``replicate sweep EXPERIMENT`` keeps the experiment's scene, desired pose, camera, control
law and stopping rules, draws N initial poses c*Mc around the desired pose, runs both
feature sets from each (``replicate.batch``), and keeps every run's status (``OUTCOMES``). The
poses are drawn first, from the seed alone, and cut into chunks of ``chunk`` runs, each
simulated on its own: the table is the same whatever runs the chunks (this process, local
worker processes or a Dask cluster) and however many workers there are.

Sampling (docs/sweep.md): the rotation thetau(c*Rc) has an angle uniform in
[0, max_angle] about an axis uniform on the sphere; the translation c*tc a length uniform
in [0, max_translation] along a direction uniform on the sphere, drawn independently.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from replicate.batch import simulate
from replicate.errors import UsageError
from replicate.experiments import Experiment
from replicate.geometry import Array, pose
from replicate.platforms import PLATFORMS
from replicate.status import Status

if TYPE_CHECKING:
    import pandas as pd

OUTCOMES = tuple(str(s) for s in Status if s not in (Status.JOINT_LIMIT, Status.INTERRUPTED))
"""The statuses a free-camera run of a sweep can end with (replicate.status)."""
DEFAULT_FOV_DEG = 180.0  # the half-space in front of the camera: the paper's unbounded image
DEFAULT_CHUNK = 2500
SETS = ("sp", "pp")


@dataclass(frozen=True)
class Sweep:
    """What a sweep draws and how it stops its runs."""

    n: int
    seed: int
    max_angle_deg: float
    max_translation_m: float
    fov_deg: float = DEFAULT_FOV_DEG
    singular_cond: float | None = None  # cond(Lhat) bound; None: the experiment's
    max_cond_lv: float | None = None  # cond(L_v) bound (s_sp); None: the experiment's
    chunk: int = DEFAULT_CHUNK

    def __post_init__(self) -> None:
        checks = [
            (self.n > 0, f"--n must be a positive number of poses, got {self.n}"),
            (0 < self.max_angle_deg <= 180, "--max-angle must be in (0, 180] degrees"),
            (self.max_translation_m > 0, "--max-translation must be positive (m)"),
            (0 < self.fov_deg <= 360, "--fov-deg must be in (0, 360] degrees"),
            (self.singular_cond is None or self.singular_cond > 0, "--singular-cond must be > 0"),
            (self.max_cond_lv is None or self.max_cond_lv > 0, "--max-cond-lv must be > 0"),
            (self.chunk > 0, "--chunk must be a positive number of runs"),
        ]
        for ok, message in checks:
            if not ok:
                raise UsageError(message)


def sample_poses(sweep: Sweep) -> tuple[Array, Array]:
    """The initial c*tc (n, 3) and thetau(c*Rc) (n, 3), from ``sweep.seed`` alone."""
    rng = np.random.default_rng(sweep.seed)
    n = sweep.n
    axis = _unit(rng.normal(size=(n, 3)))
    angle = rng.uniform(0.0, np.radians(sweep.max_angle_deg), n)
    direction = _unit(rng.normal(size=(n, 3)))
    length = rng.uniform(0.0, sweep.max_translation_m, n)
    return direction * length[:, None], axis * angle[:, None]


def _unit(a: Array) -> Array:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def sweep_experiment(exp: Experiment, sweep: Sweep) -> Experiment:
    """``exp`` with the sweep's singularity bounds; refused unless it is a free-camera
    experiment without measurement faults."""
    if PLATFORMS[exp.platform].renders:
        raise UsageError(
            f"{exp.name} is a robot experiment; sweeps simulate the free-flying camera: "
            "choose A1..A7 or a free_camera .toml"
        )
    if exp.faults.any:
        raise UsageError(f"{exp.name} injects measurement faults; sweeps do not: remove [faults]")
    stop = exp.stop
    if sweep.singular_cond is not None:
        stop = replace(stop, singular_cond=sweep.singular_cond)
    if sweep.max_cond_lv is not None:
        stop = replace(stop, max_cond_Lv=sweep.max_cond_lv)
    return replace(exp, stop=stop)


@dataclass(frozen=True)
class Task:
    """The runs [start, stop) of the sweep with one feature set."""

    features: str
    start: int
    stop: int


def tasks(sweep: Sweep) -> list[Task]:
    return [
        Task(features, start, min(start + sweep.chunk, sweep.n))
        for features in SETS
        for start in range(0, sweep.n, sweep.chunk)
    ]


def run_task(exp: Experiment, fov_deg: float, task: Task, t: Array, tu: Array) -> dict[str, Array]:
    """Simulate one chunk; the per-run figures the table keeps."""
    result = simulate(exp, task.features, pose(t, tu), fov_deg)
    return {
        "outcome": np.array(result.statuses, dtype=str),
        "steps": result.steps,
        "final_error": result.final_error,
        "final_translation_m": result.final_translation_m,
        "final_rotation_deg": result.final_rotation_deg,
    }


Runner = Callable[[list[Task]], Iterator[tuple[Task, dict[str, Array]]]]


def local_runner(exp: Experiment, sweep: Sweep, t: Array, tu: Array, workers: int) -> Runner:
    """Runs the tasks in this process (one worker) or in ``workers`` local processes."""

    def run(todo: list[Task]) -> Iterator[tuple[Task, dict[str, Array]]]:
        args = [(exp, sweep.fov_deg, task, t[task.start : task.stop], tu[task.start : task.stop])
                for task in todo]  # fmt: skip
        if workers == 1:
            for task, a in zip(todo, args, strict=True):
                yield task, run_task(*a)
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(min(workers, len(todo))) as pool:
            futures = {pool.submit(run_task, *a): task for task, a in zip(todo, args, strict=True)}
            for future in as_completed(futures):
                yield futures[future], future.result()

    return run


def dask_runner(exp: Experiment, sweep: Sweep, t: Array, tu: Array, address: str) -> Runner:
    """Runs the tasks on the Dask cluster whose scheduler is at ``address``; the workers
    need this package installed. An unreachable scheduler is a UsageError."""
    import logging

    from distributed import Client, as_completed

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        client = Client(address, timeout="3s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(
            f"cannot reach the Dask scheduler at {address!r} ({type(exc).__name__}); "
            "check the address or start one with `dask scheduler`"
        ) from None

    def run(todo: list[Task]) -> Iterator[tuple[Task, dict[str, Array]]]:
        with client:
            exp_f = client.scatter(exp, broadcast=True)
            futures = {
                client.submit(run_task, exp_f, sweep.fov_deg, task, t[task.start : task.stop],
                              tu[task.start : task.stop], pure=False): task
                for task in todo
            }  # fmt: skip
            for future in as_completed(futures):
                yield futures[future], future.result()

    return run


def run_sweep(
    exp: Experiment,
    sweep: Sweep,
    workers: int | None = None,
    scheduler: str | None = None,
    on_done: Callable[[Task], None] | None = None,
) -> pd.DataFrame:
    """The sweep's table (pandas.DataFrame): one row per run and feature set, runs in
    order, sp first."""
    import pandas as pd

    exp = sweep_experiment(exp, sweep)
    t, tu = sample_poses(sweep)
    workers = workers or os.cpu_count() or 1
    if scheduler is not None:
        runner = dask_runner(exp, sweep, t, tu, scheduler)
    else:
        runner = local_runner(exp, sweep, t, tu, workers)
    parts: dict[str, dict[int, dict[str, Array]]] = {f: {} for f in SETS}
    for task, result in runner(tasks(sweep)):
        parts[task.features][task.start] = result
        if on_done is not None:
            on_done(task)
    poses = {
        "run": np.arange(sweep.n),
        **{name: t[:, i] for i, name in enumerate(("tx", "ty", "tz"))},
        **{name: tu[:, i] for i, name in enumerate(("tux", "tuy", "tuz"))},
        "angle_deg": np.degrees(np.linalg.norm(tu, axis=1)),
        "translation_m": np.linalg.norm(t, axis=1),
    }
    frames = []
    for features in SETS:
        chunks = [parts[features][start] for start in sorted(parts[features])]
        c = {key: np.concatenate([chunk[key] for chunk in chunks]) for key in chunks[0]}
        frame = pd.DataFrame({**poses, "outcome": c["outcome"]})
        for key in ("steps", "final_error", "final_translation_m", "final_rotation_deg"):
            frame[key] = c[key]
        frame.insert(1, "features", features)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)
