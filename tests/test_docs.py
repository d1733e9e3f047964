"""The documentation stays true to the code: the generated references equal what the generator
writes now, every relative link resolves, and the catalog has a page per example part."""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reference():
    return _load("make_reference")


def test_cli_reference_is_up_to_date(reference):
    committed = (DOCS / "cli.md").read_text(encoding="utf-8")
    assert reference.cli_reference() == committed, "docs/cli.md is stale: run .venv/bin/python docs/make_reference.py"


def test_api_reference_is_up_to_date(reference):
    committed = (DOCS / "api.md").read_text(encoding="utf-8")
    assert reference.api_reference() == committed, "docs/api.md is stale: run .venv/bin/python docs/make_reference.py"


def test_cli_reference_lists_every_subcommand_and_option(reference):
    from palmopt.cli import build_parser

    text = reference.cli_reference()
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        section = text.split(f"## `palmopt {name}`", 1)[1].split("\n## ", 1)[0]
        for action in parser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}`" in section, (name, flag)
    for code in ("| 0 |", "| 1 |", "| 2 |", "| 3 |", "| 130 |"):
        assert code in text


def test_a_changed_option_changes_the_cli_reference(reference, monkeypatch):
    import palmopt.cli as cli

    before = reference.cli_reference()
    original = cli.build_parser

    def patched():
        parser = original()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices["states"].add_argument("--frobnicate", type=int, default=7, metavar="K", help="a new option")
        return parser

    monkeypatch.setattr(cli, "build_parser", patched)
    after = reference.cli_reference()
    assert after != before
    assert "| `--frobnicate` | `K` int | `7` | a new option |" in after


def test_a_changed_docstring_changes_the_api_reference(reference, monkeypatch):
    import palmopt.analyze as analyze

    before = reference.api_reference()
    monkeypatch.setattr(analyze.symmetry, "__doc__", "A changed docstring.")
    after = reference.api_reference()
    assert after != before and "A changed docstring." in after


def test_signatures_do_not_show_memory_addresses(reference):
    text = reference.api_reference()
    assert not re.search(r"at 0x[0-9a-f]+", text)
    assert "plan(part: Part, goal: str | None = None, start: str | None = None, mu_max: float | None = None" in text


# ------------------------------------------------------------------------------------ links

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~)")


def _prose(text: str, inline_code: bool = False) -> str:
    """The markdown without fenced code blocks and, unless ``inline_code``, without inline code
    (links there are not links)."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line.strip()):
            fenced = not fenced
            continue
        if not fenced:
            out.append(line if inline_code else re.sub(r"`[^`]*`", "", line))
    return "\n".join(out)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = path.read_text(encoding="utf-8")
    heads = [m.group(1) for m in re.finditer(r"^#{1,6}\s+(.*)$", _prose(text, inline_code=True), re.M)]
    return {_slug(h) for h in heads}


def _links(path: Path) -> list[str]:
    return [m.group(1) for m in LINK.finditer(_prose(path.read_text(encoding="utf-8")))]


MARKDOWN = sorted([ROOT / "README.md", *DOCS.glob("*.md"), *DOCS.glob("parts/*.md")])


def test_the_link_checker_finds_links_and_skips_code():
    sample = "see [a](docs/a.md) and ![p](img/x.png)\n```\n[no](nope.md)\n```\n`[no](x.md)`"
    assert [m.group(1) for m in LINK.finditer(_prose(sample))] == ["docs/a.md", "img/x.png"]
    assert _slug("## `palmopt.sim.verify`"[3:]) == "palmoptsimverify"
    assert _slug("Exit codes") == "exit-codes"


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path):
    broken = []
    for target in _links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = path if not file_part else (path.parent / file_part).resolve()
        if not dest.exists():
            broken.append(f"{target} (no file {dest})")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target} (no heading #{anchor} in {dest.name})")
    assert not broken, f"{path.relative_to(ROOT)}: broken links: {broken}"


# ---------------------------------------------------------------------------------- catalog


def test_the_catalog_has_a_page_per_example_part():
    parts = sorted((ROOT / "examples" / "parts").glob("*.json"))
    index = (DOCS / "parts" / "README.md").read_text(encoding="utf-8")
    assert parts
    for part_file in parts:
        name = json.loads(part_file.read_text(encoding="utf-8"))["name"]
        page = DOCS / "parts" / f"{name}.md"
        assert page.exists(), f"no catalog page for {part_file.name}: run docs/make_catalog.py"
        assert f"]({name}.md)" in index, name
        text = page.read_text(encoding="utf-8")
        assert f"`examples/parts/{part_file.name}`" in text
        for picture in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
            assert (page.parent / picture).resolve().stat().st_size < 150_000, picture


def test_the_catalog_pages_agree_with_the_part_files():
    """The header of each page states the hull and vertex counts read from its part file."""
    from palmopt import load_part

    for part_file in sorted((ROOT / "examples" / "parts").glob("*.json")):
        part = load_part(part_file)
        text = (DOCS / "parts" / f"{part.name}.md").read_text(encoding="utf-8")
        assert f"{len(part.vertices)} vertices, {len(part.hull)} hull corners" in text, part.name
        assert f"mu_max {part.mu_max:g}" in text, part.name
