"""Reading and analysing MCAP logs of runs: ``load_log``/``load_logs`` (DataFrames per
channel, cut logs included), ``analyze``/``table`` (one row of figures per run), the paper's
figures (``plots``), its claims (``claims``) and the HTML report (``report``)."""

from replicate.analysis.load import Log, load_log, load_logs
from replicate.analysis.metrics import analyze, table
from replicate.analysis.scan import LogError

__all__ = ["Log", "LogError", "analyze", "load_log", "load_logs", "table"]
