"""The documents list every key of an experiment file (docs/experiment-format.md), of a
study file (docs/studies.md) and every option of a sweep (docs/sweep.md) with its type,
range and default, generated from the sections' dataclass fields alone
(``experiments.file_keys``, ``study.study_keys``, ``sweep_cli.option_keys``): each key
once, and each as the readers check it (the readers record what they read,
``config.Table``, and must agree with the fields).

    python tests/test_experiment_format.py    # rewrites the tables in the documents
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from replicate.budget import BUDGETS_DIR, load_budget
from replicate.config import Table
from replicate.experiments import available, file_keys, parse
from replicate.platforms.arm_config import cells
from replicate.study import STUDIES_DIR, Study, study_keys
from replicate.sweep_cli import option_keys

DOCS = Path(__file__).resolve().parent.parent / "docs"
TABLES = {  # document, marker, keys, the first column's name
    "experiment-format.md": ("ranges", file_keys, "key"),
    "studies.md": ("study keys", study_keys, "key"),
    "sweep.md": ("sweep options", option_keys, "option"),
}
FAULTS = {  # optional sections no shipped file has, read too so that their keys are checked
    "pixel_noise_px": 0.5,
    "hide": {"point": 1, "from_step": 5, "steps": 2},
    "blob": {"pixel": [100.0, 100.0], "radius_px": 5.0, "from_step": 5, "steps": 2},
}


def table(doc: str) -> str:
    """The markdown table of every key of ``doc``, from the fields."""
    _, keys, first = TABLES[doc]
    rows = [f"| `{key}` | {kind} | {bounds} | {default} |" for key, (kind, bounds, default) in
            sorted(keys().items())]  # fmt: skip
    return "\n".join([f"| {first} | type | range | default |", "|---|---|---|---|", *rows])


def markers(doc: str) -> tuple[str, str]:
    marker = TABLES[doc][0]
    return f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->"


def listed(doc: str) -> str:
    text, (begin, end) = (DOCS / doc).read_text(), markers(doc)
    return text[text.index(begin) + len(begin) : text.index(end)].strip()


@pytest.mark.parametrize("doc", TABLES)
def test_the_document_lists_every_key_of_the_fields(doc):
    assert listed(doc) == table(doc), "run `python tests/test_experiment_format.py` to regenerate"


@pytest.mark.parametrize("doc", TABLES)
def test_each_key_is_listed_once(doc):
    keys = re.findall(r"^\| `([^`]+)` \|", listed(doc), flags=re.MULTILINE)
    assert keys and len(keys) == len(set(keys)) == len(TABLES[doc][1]())


def read_by_the_readers() -> dict[str, tuple[str, str, str]]:
    """What the readers record reading every shipped experiment (a claim's keys as its
    kind's, a freely named claim's as <name>)."""
    ranges: dict[str, tuple[str, str, str]] = {}
    for path in available():
        data = tomllib.loads(path.read_text())
        if data["platform"] == "arm":
            data["faults"] = FAULTS
            for cell in cells():  # each cell's keys too, under CELL_KEYS
                parse({**data, "cell": cell}, str(path), ranges)
        parse(data, str(path), ranges)
    for path in sorted(BUDGETS_DIR.glob("*.toml")):  # each budget's keys, under BUDGET_KEYS
        load_budget(str(path), ranges)
    named = {  # kind = "...": a claim named freely
        name: claim["kind"]
        for path in available()
        for per_set in tomllib.loads(path.read_text())["paper"].get("claims", {}).values()
        for name, claim in per_set.items()
        if "kind" in claim
    }
    read = {}
    for key, row in ranges.items():
        key = re.sub(r"^paper\.claims\.[^.]+\.", "paper.claims.<set>.", key)
        for name, kind in named.items():
            key = key.replace(f".{name}.kind", ".<name>.kind").replace(f".{name}.", f".{kind}.")
        read[key] = row
    return read


def test_the_study_readers_check_each_key_as_its_field_says():
    ranges: dict[str, tuple[str, str, str]] = {}
    for path in sorted(STUDIES_DIR.glob("*.toml")):
        Study.read(Table(tomllib.loads(path.read_text()), "", ranges))
    fields = study_keys()
    assert ranges and set(ranges) <= set(fields)
    for key, row in ranges.items():
        assert row == fields[key], key


def test_the_readers_check_each_key_as_its_field_says():
    fields, read = file_keys(), read_by_the_readers()
    assert set(read) <= set(fields)
    for key, (kind, bounds, default) in read.items():
        if key.endswith(".<name>.kind"):  # required where the table is named freely
            continue
        assert (kind, bounds, default) == fields[key], key


if __name__ == "__main__":
    for doc in TABLES:
        text, (begin, end) = (DOCS / doc).read_text(), markers(doc)
        head, tail = text[: text.index(begin) + len(begin)], text[text.index(end) :]
        (DOCS / doc).write_text(f"{head}\n{table(doc)}\n{tail}")
