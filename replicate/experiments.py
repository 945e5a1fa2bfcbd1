"""Experiments as data: TOML files in experiments/, parsed strictly into dataclasses.

Every number the paper leaves open is stated in the file; an unknown key, a missing one,
a value of the wrong type or out of range is an ``ExperimentError`` whose one-line message
names the key and the fix. Sections belonging to one platform (the arm's) are parsed by
that platform's own schema (``PLATFORM_SECTIONS``).
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from replicate.cameras import CameraModel
from replicate.control import DEPTHS, MATRICES
from replicate.faults import Faults, parse_faults
from replicate.features import FEATURE_SETS
from replicate.geometry import Array, pose
from replicate.platforms.arm_config import ARM_SECTIONS, parse_arm

EXPERIMENTS_DIR = Path(__file__).resolve().parent.parent / "experiments"
PLATFORMS = ("free_camera", "arm")
CAMERA_MODELS = ("perspective", "unified")


class ExperimentError(ValueError):
    """A bad experiment name or file; the message is one line naming the problem and fix."""


_REQUIRED = object()


class Table:
    """One TOML table read key by key, so that unknown keys can be reported at the end."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ExperimentError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQUIRED) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise ExperimentError(f"{self.where}: missing key '{key}'; add it to the file")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
            name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            raise ExperimentError(f"{self.where}.{key}: expected {name}, got {value!r}")
        return value

    def positive(self, key: str, default: Any = _REQUIRED) -> Any:
        """A positive number from the file; an absent optional key gives its default as it
        is (None: no bound)."""
        value = self.get(key, float, default)
        if key in self.data and not value > 0:
            raise ExperimentError(f"{self.where}.{key} must be positive, got {value}")
        return value

    def choice(self, key: str, options: tuple[str, ...], default: Any = _REQUIRED) -> str:
        value = self.get(key, str, default)
        if value not in options:
            raise ExperimentError(
                f"{self.where}.{key}: unknown value {value!r}; choose one of {', '.join(options)}"
            )
        return value

    def vector(self, key: str, n: int, default: Any = _REQUIRED) -> Array:
        value = self.get(key, list, default)
        if value is None:
            return None
        if len(value) != n or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in value
        ):
            raise ExperimentError(f"{self.where}.{key}: expected a list of {n} numbers")
        return np.array(value, dtype=float)

    def table(self, key: str, default: Any = _REQUIRED) -> Table:
        return Table(self.get(key, dict, default), f"{self.where}.{key}" if self.where else key)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = f"{self.where}: " if self.where else ""
            raise ExperimentError(
                f"{where}unknown key {unknown[0]!r}; remove it or check its spelling"
            )


@dataclass(frozen=True)
class Pose:
    """A pose as a translation (m) and a theta-u rotation (rad)."""

    translation: Array
    theta_u: Array

    @property
    def M(self) -> Array:
        return pose(self.translation, self.theta_u)

    @staticmethod
    def read(t: Table, key: str) -> Pose:
        sub = t.table(key)
        p = Pose(sub.vector("translation", 3), sub.vector("theta_u", 3))
        sub.done()
        return p


@dataclass(frozen=True)
class Control:
    gain: float  # lambda (1/s)
    dt: float  # control period (s)
    matrix: str  # one of MATRICES
    depths: str  # one of DEPTHS
    depth_scale: Array  # a_i for depths = "scaled"
    pair: tuple[int, int]  # the point pair (i, j) of xi
    max_v: float | None = None  # velocity saturation (m/s, per component), None: none
    max_w: float | None = None  # (rad/s, per component)


@dataclass(frozen=True)
class Stop:
    tolerance: float  # converged when |e| < tolerance
    max_steps: int
    divergence: float  # diverged when |e| > divergence |e0|
    singular_cond: float  # singular when cond(Lhat) > singular_cond
    in_image: bool  # a point leaving the image is lost
    max_cond_Lv: float | None = None  # singular when cond(L_v) > max_cond_Lv (s_sp)


@dataclass(frozen=True)
class Paper:
    section: str
    figure: str
    reports: str
    claims: dict[str, list[str]] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """A resolved experiment: every parameter of a run."""

    name: str
    title: str
    platform: str
    features: tuple[str, ...]
    seed: int
    paper: Paper
    camera: CameraModel
    points: Array  # the servoed points in the target frame o, (3, 3), m
    cdMo: Pose  # the target in the desired camera frame
    cdMc: Pose  # the initial camera in the desired camera frame
    control: Control
    stop: Stop
    platform_config: Any = None  # the platform's own sections, parsed by its schema
    faults: Faults = field(default_factory=Faults)  # measurement faults ([faults])
    source: str = ""  # the file it came from

    def to_json(self) -> str:
        """Every parameter as JSON (for the log's metadata)."""
        return json.dumps(_plain(self), sort_keys=True)


def _plain(x: Any) -> Any:
    if is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in fields(x)}
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


# Parsers of platform-specific sections: platform name -> (section names, parser).
PLATFORM_SECTIONS: dict[str, tuple[tuple[str, ...], Callable[[Table], Any]]] = {
    "arm": (ARM_SECTIONS, parse_arm),
}


def _camera(t: Table) -> CameraModel:
    c = t.table("camera")
    model = c.choice("model", CAMERA_MODELS)
    xi_m = c.get("xi_m", float) if model == "unified" else 0.0
    if model == "unified" and xi_m <= 0:
        raise ExperimentError("camera.xi_m must be positive for the unified model")
    width, height = c.get("width", int), c.get("height", int)
    if width <= 0 or height <= 0:
        raise ExperimentError("camera.width and camera.height must be positive pixel counts")
    cam = CameraModel(
        c.positive("fu"), c.positive("fv"), c.get("u0", float), c.get("v0", float),
        width, height, xi_m,
    )  # fmt: skip
    c.done()
    return cam


def _points(t: Table) -> Array:
    s = t.table("scene")
    raw = s.get("points", list)
    if len(raw) != 3:
        raise ExperimentError(
            f"scene.points: the features need exactly three points, got {len(raw)}; list three"
        )
    try:
        P = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        P = np.zeros(0)
    if P.shape != (3, 3):
        raise ExperimentError("scene.points: expected three [x, y, z] points (m)")
    normal = np.cross(P[1] - P[0], P[2] - P[0])
    if np.linalg.norm(normal) < 1e-9 * max(1.0, np.linalg.norm(P[1] - P[0]) ** 2):
        raise ExperimentError(
            "scene.points: the three points are aligned, which makes L_v singular "
            "(Theorem 1); move one off the line"
        )
    s.done()
    return P


def _control(t: Table) -> Control:
    c = t.table("control")
    depths = c.choice("depths", DEPTHS)
    scale = c.vector("depth_scale", 3, [1.0, 1.0, 1.0])
    if (scale <= 0).any():
        raise ExperimentError("control.depth_scale: the factors a_i must be positive")
    pair = c.get("pair", list, [0, 1])
    if (
        len(pair) != 2
        or not all(isinstance(i, int) and 0 <= i < 3 for i in pair)
        or pair[0] == pair[1]
    ):
        raise ExperimentError("control.pair: expected two different point indices in 0..2")
    control = Control(
        c.positive("gain"), c.positive("dt"), c.choice("matrix", MATRICES), depths, scale,
        (pair[0], pair[1]), c.positive("max_v", None), c.positive("max_w", None),
    )  # fmt: skip
    c.done()
    return control


def _stop(t: Table) -> Stop:
    s = t.table("stop")
    max_steps = s.get("max_steps", int)
    if max_steps <= 0:
        raise ExperimentError("stop.max_steps must be a positive integer")
    stop = Stop(
        s.positive("tolerance"), max_steps, s.positive("divergence"),
        s.positive("singular_cond"), s.get("in_image", bool), s.positive("max_cond_Lv", None),
    )  # fmt: skip
    s.done()
    return stop


def _paper(t: Table) -> Paper:
    p = t.table("paper")
    claims = p.get("claims", dict, {})
    paper = Paper(p.get("section", str), p.get("figure", str), p.get("reports", str), claims)
    p.done()
    return paper


def parse(data: dict[str, Any], source: str = "") -> Experiment:
    """An Experiment from the contents of a TOML file."""
    t = Table(data, "")
    platform = t.choice("platform", PLATFORMS)
    features = t.get("features", list)
    if not features or any(f not in FEATURE_SETS for f in features):
        raise ExperimentError(f"features: expected a list drawn from {', '.join(FEATURE_SETS)}")
    platform_config = None
    if platform in PLATFORM_SECTIONS:
        sections, parser = PLATFORM_SECTIONS[platform]
        platform_config = parser(t)
        t.used.update(sections)
    exp = Experiment(
        name=t.get("name", str),
        title=t.get("title", str),
        platform=platform,
        features=tuple(features),
        seed=t.get("seed", int, 0),
        paper=_paper(t),
        camera=_camera(t),
        points=_points(t),
        cdMo=Pose.read(t, "desired"),
        cdMc=Pose.read(t, "initial"),
        control=_control(t),
        stop=_stop(t),
        platform_config=platform_config,
        faults=parse_faults(t),
        source=source,
    )
    if exp.faults.blob is not None and platform != "arm":
        raise ExperimentError("faults.blob needs rendered images: use it in a robot experiment")
    t.done()
    return exp


def load(path: Path) -> Experiment:
    """Read and parse one experiment file."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ExperimentError(f"no such experiment file: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{path}: not valid TOML ({exc}); fix the syntax") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ExperimentError(f"{path}: cannot read the file ({exc})") from None
    try:
        return parse(data, str(path))
    except ExperimentError as exc:
        raise ExperimentError(f"{path.name}: {exc}") from None


def available() -> list[Path]:
    """The experiment files shipped in experiments/, simulations (A) before robot runs (B)."""
    return sorted(EXPERIMENTS_DIR.glob("*.toml"))


def resolve(name: str) -> Experiment:
    """An experiment by name (A2), robot number (3 for B3) or path to a TOML file."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return load(path)
    key = f"B{name}" if name.isdigit() else name.upper()
    for candidate in available():
        if candidate.stem.upper() == key:
            return load(candidate)
    names = ", ".join(p.stem for p in available())
    robots = [p.stem[1:] for p in available() if p.stem.startswith("B")]
    numbers = f" ({robots[0]}..{robots[-1]} for the robot runs)" if robots else ""
    raise ExperimentError(
        f"unknown experiment {name!r}; choose one of {names}{numbers} or a .toml file"
    )
