"""docs/experiment-format.md lists every key of an experiment file with its type, range and
default as the readers check them: the table is generated from the readers themselves
(``config.Table`` records what each reads) and must equal the one in the document.

    python tests/test_experiment_format.py    # rewrites the table in the document
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from replicate.experiments import available, parse, robots_shipped

DOC = Path(__file__).resolve().parent.parent / "docs" / "experiment-format.md"
BEGIN, END = "<!-- ranges: begin -->", "<!-- ranges: end -->"
FAULTS = {  # optional sections no shipped file has, read too so that their keys are listed
    "pixel_noise_px": 0.5,
    "hide": {"point": 1, "from_step": 5, "steps": 2},
    "blob": {"pixel": [100.0, 100.0], "radius_px": 5.0, "from_step": 5, "steps": 2},
}


def table() -> str:
    """The markdown table of every key the readers read from the shipped experiments (a
    claim's keys once, whatever feature set it is stated for)."""
    ranges: dict[str, tuple[str, str, str]] = {}
    for path in (path for robot in robots_shipped() for path in available(robot)):
        data = tomllib.loads(path.read_text())
        if data["platform"] == "arm":
            data["faults"] = FAULTS
        parse(data, str(path), ranges)
    keys = {
        re.sub(r"^paper\.claims\.[^.]+\.", "paper.claims.<set>.", k): v for k, v in ranges.items()
    }
    rows = [f"| `{key}` | {kind} | {bounds} | {default} |" for key, (kind, bounds, default) in
            sorted(keys.items())]  # fmt: skip
    return "\n".join(["| key | type | range | default |", "|---|---|---|---|", *rows])


def test_the_document_lists_every_key_as_the_readers_check_it():
    text = DOC.read_text()
    listed = text[text.index(BEGIN) + len(BEGIN) : text.index(END)].strip()
    assert listed == table(), "run `python tests/test_experiment_format.py` to regenerate"


if __name__ == "__main__":
    text = DOC.read_text()
    head, tail = text[: text.index(BEGIN) + len(BEGIN)], text[text.index(END) :]
    DOC.write_text(f"{head}\n{table()}\n{tail}")
