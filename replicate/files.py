"""Reading the project's TOML files (experiments, cells, studies): at most a page each,
a file that cannot be read refused in one line naming it."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from replicate.config import ExperimentError

MAX_FILE_BYTES = 1 << 20
"""An experiment, cell or study file is a page of TOML: a larger one is refused before it
is parsed."""


def read_toml(path: Path, what: str = "experiment") -> dict[str, Any]:
    """The contents of a TOML file of at most MAX_FILE_BYTES; a file that cannot be read is
    one ExperimentError line naming it (``what``: the kind of file)."""
    a = "an" if what[:1] in tuple("aeiou") else "a"
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ExperimentError(
                f"{path}: larger than {MAX_FILE_BYTES >> 10} KiB; {a} {what} file is a page of TOML"
            )
        return tomllib.loads(path.read_text())
    except ExperimentError:
        raise
    except FileNotFoundError:
        raise ExperimentError(f"no such {what} file: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{path}: not valid TOML ({exc}); fix the syntax") from None
    except RecursionError:
        raise ExperimentError(f"{path}: tables or arrays nested too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the path
        raise ExperimentError(f"{path}: cannot read the file ({exc})") from None
