"""Replicator of Tatsambon Fomena, Tahri and Chaumette (T-RO 2011): visual servoing from
three points."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fomena-vs-replicator")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"
