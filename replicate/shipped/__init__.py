"""The files shipped with the package: the experiments and the URDFs, the top-level
experiments/ and urdf/ of the source tree, installed as the data packages
``replicate.shipped.experiments`` and ``replicate.shipped.urdf`` (pyproject.toml)."""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path


def _folder(package: str, source: str) -> Path:
    """The folder of a data package where it is installed (a wheel, or an editable install
    that maps it onto the source tree), else the source tree's own ``source`` folder."""
    spec = find_spec(package)
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    return Path(__file__).resolve().parents[2] / source


EXPERIMENTS_DIR = _folder("replicate.shipped.experiments", "experiments")
URDF_DIR = _folder("replicate.shipped.urdf", "urdf")
