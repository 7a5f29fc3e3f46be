"""The documentation: the README stays a short front page, the scenario-format page is
the code's own declarations, and the MkDocs site builds strictly (a broken link or
anchor, or a page missing from the nav, fails)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT
from robocosim.orchestrator.system import scenario as sc
from robocosim.orchestrator.system.scenario_format import markdown

README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_scenario_format_page_is_made_from_the_code():
    page = (ROOT / "docs" / "scenario-format.md").read_text(encoding="utf-8")
    assert page == markdown(), "docs/scenario-format.md is stale: run bash dev/scenario-format"


def test_scenario_format_page_has_a_row_for_every_key_the_scenario_reader_takes():
    page = markdown()
    for section, keys in sc.SCHEMA.items():
        heading = f"## `[{section}]`" if section else "## Top level"
        part = page.split(heading, 1)[1].split("\n## ", 1)[0]
        for key in keys:
            assert f"| `{key}` |" in part, f"{section}.{key} missing from its table"
    for key in sc.PORT_KEYS:
        assert f"| `{key}` |" in page.split("## `[ports]`", 1)[1]


def test_a_scenario_key_without_words_stops_the_page(monkeypatch):
    monkeypatch.setitem(sc.SCHEMA["output"], "new_key", int)
    with pytest.raises(KeyError, match="output.new_key"):
        markdown()


def test_readme_is_a_front_page_of_two_screens_with_links_that_exist():
    lines = README.splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines: move the detail into docs/"
    assert "../shared" not in README  # not in a clone, nor in the wheel's metadata
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README)
    assert len(links) >= 10
    for link in links:
        assert (ROOT / link).exists(), f"README.md links to {link}, which does not exist"
    quick = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"^bash (dev/\S+)", quick, re.M)
    assert commands == ["dev/run-main-job", "dev/run-tests"]
    assert all((ROOT / c).is_file() for c in commands)


def _build(config, site):
    pytest.importorskip("mkdocs", reason="mkdocs not installed (pip install -e '.[test]')")
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-f", str(config), "-d", str(site)],
                          capture_output=True, text=True, timeout=120)


def test_mkdocs_site_builds_strictly(tmp_path):
    done = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "site" / "scenario-format" / "index.html").is_file()
    assert (tmp_path / "site" / "studies" / "robustness" / "index.html").is_file()


def test_a_broken_link_fails_the_strict_build(tmp_path):
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    with open(tmp_path / "docs" / "layout.md", "a", encoding="utf-8") as f:
        f.write("\nSee [the speed page](speed.md#no-such-heading).\n")
    done = _build(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert done.returncode != 0 and "no-such-heading" in done.stderr


def test_files_the_pages_name_exist():
    """A page that names `orchestrator/x.py` names a file of this tree (modules move)."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    top = "orchestrator|models|fmus|controllers|tests|benchmarks|dev|scenarios|src"
    named = {(page.name, m.rstrip("/.")) for page in pages
             for m in re.findall(rf"`((?:{top})/[A-Za-z0-9_./-]+)`",
                                 page.read_text(encoding="utf-8"))
             if not m.startswith("fmus/build")}  # built, not in the tree
    assert len(named) > 10
    missing = sorted((page, path) for page, path in named if not (ROOT / path).exists())
    assert not missing, missing


def test_every_shipped_scenario_is_on_the_scenarios_page():
    page = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    stems = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    assert len(stems) >= 5
    assert [s for s in stems if f"| `{s}` |" not in page] == []
