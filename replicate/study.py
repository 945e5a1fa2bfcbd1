"""Robot studies: many runs of a robot experiment, each with factors drawn at random.

A study file (docs/studies.md) names a base robot experiment (1..5 or a file), the feature
sets, the number of runs, the seed, and the factors drawn per run, each with its
distribution and range (the factors, and what each changes: ``replicate.study_factors``); its
``map``, two factors drawn against each other on the figure.

Every factor of run r draws from its own generator, seeded from (study seed, r, the
factor's index in ``FACTORS``) through numpy's SeedSequence, and the run's pixel noise from
(study seed, r, ``NOISE_STREAM``): a run's factors and noise depend on nothing else, so a
row is the same whatever the worker count, the order of the runs, the other factors, or an
interruption and ``--resume``. Each feature set runs with the same draws (paired runs).
Run -1, the reference (``reference = true``), is the base experiment as it is.

One run (``run_one``, on a worker): the Experiment variant (``dataclasses.replace``), then
``runner.run`` into a log in a temporary directory (kept only with --keep-logs), the log's
``metrics.analyze`` row, the log deleted. A drawn pose that the arm cannot reach, or from
which a point is not in the initial image, is a row with outcome ``refused`` and the
one-line reason; it never stops the study.
"""

from __future__ import annotations

import json
import math
import tempfile
import threading
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from replicate.config import (
    LIMIT,
    MAX_SEED,
    ExperimentError,
    Table,
    check_option,
    choice,
    custom,
    flag,
    integer,
    key_rows,
    read_field,
    read_fields,
    seed,
    text,
)  # fmt: skip
from replicate.experiment import plain_name
from replicate.experiments import EXPERIMENTS_DIR, Experiment, read_toml, resolve
from replicate.features import FEATURE_SETS
from replicate.platforms import PLATFORMS
from replicate.renderers import RENDERERS
from replicate.stopping import MAX_STEPS
from replicate.study_factors import FACTORS, Draw, unit

if TYPE_CHECKING:
    import pandas as pd

    from replicate.executor import Call, Runner, Stop


DISTRIBUTIONS = ("uniform", "loguniform")
NOISE_STREAM = 1000
"""The SeedSequence key of a run's pixel noise (beside the factors' indices)."""
REFERENCE_RUN = -1
REFUSED = "refused"
"""The outcome of a run whose drawn variant cannot start (the reason says why)."""
MAX_RUNS = 100_000
METRICS = (
    "steps", "final_e", "final_translation_mm", "final_rotation_deg", "max_v_m_s",
    "max_v_smooth_m_s", "mean_v_m_s", "max_w_rad_s", "max_cond_Lv", "image_deviation_px",
    "t_1pct_s",
)  # fmt: skip
"""The figures of ``metrics.analyze`` a study's table keeps, after the factors, the
outcome and its reason."""


@dataclass(frozen=True)
class Factor:
    name: str  # a key of FACTORS
    distribution: str = choice(DISTRIBUTIONS, "uniform")
    low: float = 0.0  # the factor's range (its table's ``range``, read with the factor's bounds)
    high: float = 0.0

    def draw(self, rng: np.random.Generator) -> float:
        if FACTORS[self.name].integer:
            return float(rng.integers(int(self.low), int(self.high), endpoint=True))
        if self.distribution == "loguniform":
            return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))
        return float(rng.uniform(self.low, self.high))

    @staticmethod
    def read(t: Table, name: str) -> Factor:
        """A factor's table: its distribution, and its range within the factor's own."""
        kind = FACTORS[name]
        f = t.table(name)
        distribution = read_field(Factor, "distribution", f)
        f.note("range", kind.range_kind(), kind.bounds())
        low, high = f.vector("range", 2, high=LIMIT)  # finite; the factor's bounds below
        if not (kind.low < low if kind.above else kind.low <= low) or not low <= high <= kind.high:
            raise ExperimentError(
                f"{f.where}.range: expected {kind.bounds()} ({kind.what}), got [{low:g}, {high:g}]"
            )
        if kind.integer and not (low.is_integer() and high.is_integer()):
            raise ExperimentError(f"{f.where}.range: expected integers ({kind.what})")
        if distribution == "loguniform" and kind.integer:
            raise ExperimentError(f"{f.where}.distribution: {name} draws integers; use uniform")
        if distribution == "loguniform" and low <= 0:
            raise ExperimentError(f"{f.where}.range: a loguniform factor needs low > 0")
        f.done()
        return Factor(name, distribution, float(low), float(high))


def _features(t: Table, key: str, default: Any) -> tuple[str, ...]:
    features = t.get(key, list, list(default))
    names = [f for f in features if isinstance(f, str) and f in FEATURE_SETS]
    if not features or len(set(names)) < len(features):
        raise ExperimentError(
            f"features: expected distinct names drawn from {', '.join(FEATURE_SETS.names())}"
        )
    return tuple(features)


def _map(t: Table, key: str, default: Any) -> tuple[str, str] | None:
    names = t.get(key, list, default)
    drawn = t.data.get("factors", {})
    known = names is None or all(isinstance(n, str) and n in drawn for n in names)
    if not known or (names is not None and (len(names) != 2 or names[0] == names[1])):
        raise ExperimentError(f"{key}: expected two different factors of the study's [factors]")
    return None if names is None else tuple(names)


def _factors(t: Table, key: str, default: Any) -> tuple[Factor, ...]:
    factors = t.table(key)
    unknown = sorted(set(factors.data) - set(FACTORS))
    if unknown:
        raise ExperimentError(
            f"factors: unknown factor {unknown[0]!r}; choose from {', '.join(FACTORS)}"
        )
    if not factors.data:
        raise ExperimentError(f"factors: expected at least one of {', '.join(FACTORS)}")
    read = tuple(Factor.read(factors, name) for name in FACTORS if name in factors.data)
    factors.done()
    return read


@dataclass(frozen=True, kw_only=True)
class Study:
    """A study file, read strictly (``read``); ``n`` and ``seed`` as --n and --seed set them."""

    name: str = custom("string", "a plain name, <= 64 characters", plain_name)
    title: str = text()
    experiment: str = text()  # the base: 1..5 or a .toml file (relative to the study file)
    features: tuple[str, ...] = custom(
        "list of names", f"distinct, of {', '.join(FEATURE_SETS.names())}", _features, ("sp", "pp")
    )
    n: int = integer(1, MAX_RUNS)
    seed: int = seed()
    factors: tuple[Factor, ...] = custom(
        "tables", f"one per factor, of {', '.join(FACTORS)}", _factors
    )
    reference: bool = flag(True)  # run -1: the base experiment as it is
    max_steps: int | None = integer(1, MAX_STEPS, None)  # the base's stop.max_steps replaced
    renderer: str | None = choice(RENDERERS, None)  # None: the base's
    map: tuple[str, str] | None = custom(  # drawn against each other on the figure's map row
        "list of 2 names", "two factors of the study", _map, None
    )

    def with_options(self, n: int | None, seed: int | None) -> Study:
        """The study with --n and --seed where given, checked as the file's are."""
        n, seed = check_option(Study, "n", n, "--n"), check_option(Study, "seed", seed, "--seed")
        return replace(self, n=self.n if n is None else n, seed=self.seed if seed is None else seed)

    def runs(self) -> list[int]:
        """The run indices: the reference (-1) first where there is one, then 0..n-1."""
        return [REFERENCE_RUN] * self.reference + list(range(self.n))

    def to_json(self) -> str:
        """The study as JSON (its table's metadata), ``map`` only where set: a study without
        one writes what it wrote before the key."""
        data = asdict(self)
        if self.map is None:
            del data["map"]
        return json.dumps(data, sort_keys=True)

    @staticmethod
    def read(t: Table) -> Study:
        study = read_fields(Study, t)
        t.done()
        return study


def study_keys() -> dict[str, tuple[str, str, str]]:
    """Every key of a study file, with its type, range and default, from the fields of
    Study and Factor and the factors' bounds (docs/studies.md)."""
    rows = key_rows(Study)
    for name, kind in FACTORS.items():
        rows |= key_rows(Factor, f"factors.{name}.")
        rows[f"factors.{name}.range"] = (kind.range_kind(), kind.bounds(), "required")
    return rows


STUDIES_DIR = EXPERIMENTS_DIR / "studies"


def find(name: str) -> Path:
    """A study file by path, or a shipped study by name (``hand_eye_B1``)."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return path
    shipped = STUDIES_DIR / f"{name}.toml"
    if shipped.is_file():
        return shipped
    names = ", ".join(p.stem for p in sorted(STUDIES_DIR.glob("*.toml")))
    raise ExperimentError(f"unknown study {name!r}; choose one of {names} or a .toml file")


def load(path: Path) -> Study:
    """Read one study file; a bad one is one ExperimentError line naming the file."""
    data = read_toml(path, "study")
    try:
        return Study.read(Table(data, ""))
    except ExperimentError as exc:
        raise ExperimentError(f"{path.name}: {exc}") from None


def base_experiment(study: Study, folder: Path) -> Experiment:
    """The study's base robot experiment, read now (its file may change between studies),
    with the study's renderer and max_steps where it sets them."""
    name = study.experiment
    if name.endswith(".toml") and not Path(name).is_absolute():
        name = str(folder / name)
    exp = resolve(name)
    if not PLATFORMS[exp.platform].renders:
        raise ExperimentError(
            f"experiment: {exp.name} is a free-camera experiment; studies run robot "
            "experiments (1..5 or an arm .toml); for the free camera use replicate sweep"
        )
    for factor in study.factors:
        why = FACTORS[factor.name].refuse(exp, factor.low, factor.high)
        if why is not None:
            raise ExperimentError(f"factors.{factor.name}: {why}")
    if study.renderer is not None:
        exp = replace(exp, platform_config=replace(exp.platform_config, renderer=study.renderer))
    if study.max_steps is not None:
        exp = replace(exp, stop=replace(exp.stop, max_steps=study.max_steps))
    return exp


def generator(seed: int, run: int, stream: int) -> np.random.Generator:
    """The generator of one stream (a factor's index, or NOISE_STREAM) of one run."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run + 1, stream)))


def draw(study: Study, run: int) -> Draw:
    """The factors of run ``run`` (none for the reference run)."""
    values, directions = {}, {}
    for factor in study.factors if run != REFERENCE_RUN else ():
        rng = generator(study.seed, run, list(FACTORS).index(factor.name))
        values[factor.name] = factor.draw(rng)
        if FACTORS[factor.name].directions:
            directions[factor.name] = unit(rng, FACTORS[factor.name].directions)
    noise = generator(study.seed, run, NOISE_STREAM).integers(0, MAX_SEED, endpoint=True)
    return Draw(values, directions, int(noise))


def variant(exp: Experiment, study: Study, d: Draw, keep_images: bool) -> Experiment:
    """The base experiment with run ``d``'s factors, each applied once (a pair drawn as one
    pose, once for both); no images logged unless ``keep_images`` (a kept log keeps the
    base's image_every)."""
    config = exp.platform_config
    if not keep_images:
        config = replace(config, image_every=0)
    exp = replace(exp, platform_config=config, seed=d.noise_seed)
    applied = set()
    for name in d.values:
        apply = FACTORS[name].apply
        if apply not in applied:
            exp = apply(exp, d, name)
            applied.add(apply)
    return exp


def base_factors(exp: Experiment, study: Study) -> dict[str, float]:
    """The factors' values in the base experiment itself (the reference run's row)."""
    return {f.name: FACTORS[f.name].base(exp) for f in study.factors}


@dataclass(frozen=True)
class Task:
    """One run of the study with one feature set."""

    run: int
    features: str


def log_name(task: Task) -> str:
    return (
        f"run-{task.run:05d}-{task.features}.mcap"
        if task.run >= 0
        else (f"reference-{task.features}.mcap")
    )


def run_one(exp: Experiment, study: Study, task: Task, logs: Path | None) -> dict[str, Any]:
    """One run's row: its factors, outcome, reason and figures (``METRICS``); its log in
    ``logs`` where given, else in a temporary directory, deleted. The reference run keeps
    the base's own seed."""
    from replicate.analysis.load import load_log
    from replicate.analysis.metrics import analyze
    from replicate.runner import run

    _thread_lock_for_tqdm()
    d = draw(study, task.run) if task.run != REFERENCE_RUN else Draw({}, {}, exp.seed)
    factors = base_factors(exp, study) if task.run == REFERENCE_RUN else d.values
    head = {"run": task.run, "features": task.features, **factors}
    with tempfile.TemporaryDirectory(prefix="replicate-study-") as tmp:
        path = (logs or Path(tmp)) / log_name(task)
        try:
            summary = run(variant(exp, study, d, logs is not None), task.features, path)
        except ExperimentError as exc:
            return (
                head | {"outcome": REFUSED, "reason": str(exc)} | dict.fromkeys(METRICS, math.nan)
            )
        row = analyze(load_log(path))
    return (
        head
        | {"outcome": row["outcome"], "reason": summary.reason}
        | {key: row[key] for key in METRICS}
    )


def _thread_lock_for_tqdm() -> None:
    """runner.run's (disabled) progress bar with a thread lock: tqdm's default one holds a
    multiprocessing semaphore, which a worker killed by a stopped study would leave to the
    resource tracker (a warning on exit)."""
    from tqdm import tqdm

    if not hasattr(tqdm, "_lock"):
        tqdm.set_lock(threading.RLock())


@dataclass(frozen=True)
class Work:
    """What every run of a study shares (``replicate.executor.Jobs``)."""

    exp: Experiment
    study: Study
    logs: Path | None

    def job(self, task: Task, exp: Any = None) -> Call:
        return run_one, (self.exp if exp is None else exp, self.study, task, self.logs)


def tasks(study: Study) -> list[Task]:
    return [Task(run, features) for run in study.runs() for features in study.features]


def columns(study: Study) -> list[str]:
    """The table's columns, in order (docs/studies.md)."""
    return ["run", "features", *(f.name for f in study.factors), "outcome", "reason", *METRICS]


def table(rows: Iterable[dict[str, Any]], study: Study) -> pd.DataFrame:
    """The rows as a DataFrame, sorted by run and feature set (the study's order), typed
    the same however the rows came (a worker's dict, or a line of the partial file)."""
    import pandas as pd

    order = {f: i for i, f in enumerate(study.features)}
    rows = sorted(rows, key=lambda r: (r["run"], order[r["features"]]))
    df = pd.DataFrame(rows, columns=columns(study))
    types = {"run": "int64", "features": "str", "outcome": "str", "reason": "str"}
    return df.astype({c: types.get(c, "float64") for c in df.columns}).reset_index(drop=True)


def run_study(
    exp: Experiment,
    study: Study,
    runner: Runner,
    done: Iterable[dict[str, Any]] = (),
    on_row: Callable[[dict[str, Any]], None] | None = None,
    stop: Stop = lambda: None,
    logs: Path | None = None,
) -> pd.DataFrame:
    """The study's table: the rows ``done`` (a resumed study's) and those of the other runs
    on ``runner``, each passed to ``on_row`` as it finishes; stopped by ``stop()``, it holds
    the runs finished (``complete`` says whether all are)."""
    rows = list(done)
    have = {(row["run"], row["features"]) for row in rows}
    todo = [task for task in tasks(study) if (task.run, task.features) not in have]
    if todo:
        for _, row in runner(Work(exp, study, logs), todo, stop):
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return table(rows, study)


def complete(df: pd.DataFrame, study: Study) -> bool:
    """Whether ``df`` holds every run of ``study``."""
    return len(df) == len(tasks(study))
