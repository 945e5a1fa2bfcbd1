"""Experiments as data: TOML files in experiments/, parsed strictly into an Experiment
(``replicate.experiment``).

Every number the paper leaves open is stated in the file. Each section is read by the
component that owns it (replicate.config says how): [camera] by its camera model
(replicate.cameras), [control] by replicate.control, [stop] by replicate.stopping,
[faults] by replicate.faults, and a platform's own sections ([hand_eye], [vision]) by that
platform (replicate.platforms), a robot experiment with the robot cell it runs on
(experiments/cells/, ``replicate.platforms.arm_config.Cell``). This module reads the rest
([paper], [scene], the poses) and checks what spans sections, so that a file is accepted
or refused before anything runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from replicate import shipped
from replicate.budget import BUDGET_KEYS, Budget
from replicate.cameras import CAMERA_MODELS, CameraModel, believed_keys, read_camera
from replicate.claims import claim_keys, variant_runs
from replicate.config import (
    ExperimentError,
    Pose,
    Table,
    key_rows,
    read_field,
)  # fmt: skip
from replicate.experiment import Experiment, Paper
from replicate.features import FEATURE_SETS
from replicate.files import read_toml
from replicate.geometry import Array, inverse, transform_points
from replicate.platforms import PLATFORMS
from replicate.platforms.arm_config import (
    CELL_KEYS,
    DEFAULT_CELL,
    ArmConfig,
    Cell,
    HandEye,
    cell_stem,
    check_cell,
)  # fmt: skip
from replicate.variants import VARIANTS

EXPERIMENTS_DIR = shipped.EXPERIMENTS_DIR


def file_keys() -> dict[str, tuple[str, str, str]]:
    """Every key an experiment file can hold, with its type, range and default, from the
    sections' fields alone (docs/experiment-format.md): the top level's, the paper's and
    its claims', every camera model's and every platform's, a cell file's and a budget
    file's (``replicate.budget``)."""
    rows = key_rows(Experiment) | key_rows(Paper, "paper.") | claim_keys("paper.claims.<set>.")
    rows["camera.model"] = ("choice", ", ".join(CAMERA_MODELS.names()), "required")
    for name in CAMERA_MODELS:
        rows |= key_rows(CAMERA_MODELS[name], "camera.") | believed_keys(CAMERA_MODELS[name])
    for name in PLATFORMS:
        if PLATFORMS[name].config is not None:
            rows |= key_rows(PLATFORMS[name].config)
    cell = key_rows(Cell)  # the keys a robot experiment takes from its cell's file
    rows = {key: row for key, row in rows.items() if key not in cell}
    rows |= key_rows(HandEye, "hand_eye.") | {CELL_KEYS + k: row for k, row in cell.items()}
    return rows | key_rows(Budget, BUDGET_KEYS)


def _check_features(
    names: tuple[str, ...], points: Array, cdMo: Pose, pair: tuple[int, int]
) -> None:
    """Each feature set built once at the desired pose: it takes these points (s_sp needs
    exactly three)."""
    cdP = transform_points(cdMo.M, points)
    p_star = cdP / np.linalg.norm(cdP, axis=-1, keepdims=True)
    for name in names:
        try:
            FEATURE_SETS[name](p_star, pair)
        except ValueError as exc:
            raise ExperimentError(f"features: s_{name} does not fit this scene: {exc}") from None


def _check_indices(exp: Experiment) -> None:
    """Point indices and per-point lists of other sections against the scene's points."""
    n = len(exp.points)
    if max(exp.control.pair) >= n:
        raise ExperimentError(f"control.pair: expected point indices in 0..{n - 1}")
    if exp.control.depth_scale is not None and len(exp.control.depth_scale) != n:
        raise ExperimentError(f"control.depth_scale: expected {n} factors, one per point")
    if exp.faults.hide is not None and exp.faults.hide.point >= n:
        raise ExperimentError(f"faults.hide.point: expected a point index in 0..{n - 1}")


def _check_view(points: Array, camera: CameraModel, cdMo: Pose, cdMc: Pose) -> None:
    """Every point in front of the desired and the initial camera, neither in the points'
    plane: the geometry the features need, refused in one line before anything runs."""
    for what, cMo in (("desired", cdMo.M), ("initial", inverse(cdMc.M) @ cdMo.M)):
        cP = transform_points(cMo, points)
        behind = np.flatnonzero(~camera.projectable(cP))
        if len(behind):
            raise ExperimentError(
                f"{what} pose: point(s) {', '.join(map(str, behind))} behind the camera; "
                "choose a pose that looks at the target"
            )
        normal = np.cross(cP[1] - cP[0], cP[2] - cP[0])
        if abs(normal @ cP[0]) < 1e-9 * np.linalg.norm(normal) * max(1.0, abs(cP).max()):
            raise ExperimentError(
                f"{what} pose: the camera centre lies in the plane of the points, where the "
                "features are undefined; move it off the plane"
            )


def parse(
    data: dict[str, Any], source: str = "", ranges: dict[str, tuple[str, str, str]] | None = None
) -> Experiment:
    """An Experiment from the contents of a TOML file; ``ranges``, where given, receives the
    type, range and default of every key read (``config.Table``)."""
    t = Table(data, "", ranges)

    def read(name: str) -> Any:
        return read_field(Experiment, name, t)

    platform = PLATFORMS[read("platform")]
    name = read("name")
    points, (camera, believed) = read("points"), read_camera(t)
    cdMo, cdMc = read("cdMo"), read("cdMc")
    _check_view(points, camera, cdMo, cdMc)  # before any feature is computed at these poses
    control = read("control")
    features = read("features")
    _check_features(features, points, cdMo, control.pair)
    config = platform.read(t)
    exp = Experiment(
        name=name + _on_cell(config),
        title=read("title"),
        platform=t.data["platform"],
        features=features,
        seed=read("seed"),
        paper=Paper.read(t, features),
        camera=camera,
        believed_camera=believed,
        points=points,
        cdMo=cdMo,
        cdMc=cdMc,
        control=control,
        stop=read("stop"),
        platform_config=config,
        faults=read("faults"),
        sensing=read("sensing"),
        source=source,
    )
    if exp.faults.blob is not None and not platform.renders:
        raise ExperimentError("faults.blob needs rendered images: use it in a robot experiment")
    _check_indices(exp)
    platform.check(exp)
    for _, variant in variant_runs(exp.paper.claims):
        VARIANTS[variant](exp)  # refused here where the variant does not apply
    t.done()
    return exp


def _on_cell(config: Any) -> str:
    """What an experiment's name adds on a cell other than the default: ``-<cell>``
    (B1-panda), so that its logs and report rows stand apart from the paper's robot's."""
    if isinstance(config, ArmConfig) and cell_stem(config.cell) != DEFAULT_CELL:
        return f"-{cell_stem(config.cell)}"
    return ""


def rerun_name(exp: Experiment) -> str:
    """What names ``exp`` on a command line: a shipped experiment's id (B1), else its file
    (else its name)."""
    if not exp.source:
        return exp.name
    source = Path(exp.source)
    return source.stem if source.parent == EXPERIMENTS_DIR else str(source)


def cell_option(exp: Experiment) -> str:
    """The option that reruns ``exp`` on its cell (`` --cell iiwa``), or nothing on the
    default cell and for an experiment that runs on none."""
    config = exp.platform_config
    if isinstance(config, ArmConfig) and cell_stem(config.cell) != DEFAULT_CELL:
        return f" --cell {config.cell}"
    return ""


def _on(data: dict[str, Any], path: Path, cell: str | None) -> dict[str, Any]:
    """A file's contents on ``cell`` (--cell) where given, else on the cell the file names,
    a cell file named relative to the experiment's file."""
    if cell is None:
        named = data.get("cell")
        if isinstance(named, str) and named.endswith(".toml"):
            return {**data, "cell": str(path.parent / named)}
        return data
    check_cell(cell, "--cell")
    platform = data.get("platform")
    if not (platform in PLATFORMS.names() and PLATFORMS[platform].config is ArmConfig):
        raise ExperimentError(
            f'--cell: a cell runs robot experiments (platform = "arm"); {path.stem} is not one'
        )
    return {**data, "cell": cell}


def load(path: Path, cell: str | None = None) -> Experiment:
    """Read and parse one experiment file; a robot experiment on ``cell`` (--cell: a cell's
    name or file) where given, else on the cell the file names (by default DEFAULT_CELL)."""
    data = _on(read_toml(path), path, cell)
    try:
        return parse(data, str(path))
    except ExperimentError as exc:
        raise ExperimentError(f"{path.name}: {exc}") from None


def available() -> list[Path]:
    """The experiment files shipped in experiments/, simulations (A) before robot runs (B)."""
    return sorted(EXPERIMENTS_DIR.glob("*.toml"))


def shipped_on(cell: str | None) -> list[Experiment]:
    """Every shipped experiment (``all``); on ``cell``, every shipped robot experiment."""
    experiments = [load(path) for path in available()]
    if cell is None:
        return experiments
    robots = [exp for exp in experiments if isinstance(exp.platform_config, ArmConfig)]
    return [load(Path(exp.source), cell) for exp in robots]


def resolve(name: str, cell: str | None = None) -> Experiment:
    """An experiment by name (A2), robot number (3 for B3) or path to a TOML file; a robot
    experiment on ``cell`` where given (``--cell panda``)."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return load(path, cell)
    key = f"B{name}" if name.isdigit() else name.upper()
    for candidate in available():
        if candidate.stem.upper() == key:
            return load(candidate, cell)
    names = ", ".join(p.stem for p in available())
    robots = [p.stem[1:] for p in available() if p.stem.startswith("B")]
    numbers = f" ({robots[0]}..{robots[-1]} for the robot runs)" if robots else ""
    raise ExperimentError(
        f"unknown experiment {name!r}; choose one of {names}{numbers} or a .toml file"
    )
