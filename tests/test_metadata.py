"""The version is stated once (pyproject.toml) and read everywhere else."""

from __future__ import annotations

from importlib.metadata import version
from pathlib import Path

import yaml

import intermittent_env

ROOT = Path(__file__).resolve().parents[1]


def test_version_comes_from_the_package_metadata() -> None:
    assert intermittent_env.__version__ == version("intermittent-mas")


def test_citation_names_the_paper_and_this_version() -> None:
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert citation["version"] == version("intermittent-mas")
    paper = citation["preferred-citation"]
    assert paper["title"].startswith("Controller Synthesis for Multi-Agent Systems")
    assert [a["family-names"] for a in paper["authors"]] == [
        "Xu", "Zegers", "Wu", "Dixon", "Topcu"]
