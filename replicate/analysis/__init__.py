"""Reading and analysing MCAP logs of runs: ``load_log``/``load_logs`` (DataFrames per
channel, cut logs included), ``analyze``/``table`` (one row of figures per run), the paper's
figures (``plots``), its claims (``claims``) and the HTML report (``report``).

The names are imported on first use (PEP 562), so that building the command line, which
imports ``replicate.analysis.cli``, does not import pandas for every command.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_HOMES = {
    "Log": "load",
    "load_log": "load",
    "load_logs": "load",
    "analyze": "metrics",
    "table": "metrics",
    "LogError": "scan",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_HOMES[name]}"), name)
