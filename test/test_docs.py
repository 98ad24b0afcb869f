"""The README and docs/ stay true: tables come from the code, commands, targets, parameters and
links they name exist."""

import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
TEXT = {p: p.read_text() for p in PAGES}
ALL = "\n".join(TEXT.values())


def _rel(p: Path) -> str:
    return str(p.relative_to(REPO))


def test_readme_is_short_and_links_every_docs_page():
    readme = TEXT[README]
    assert len(readme.splitlines()) <= 200, "the README stays short; detail goes to docs/"
    for page in PAGES[1:]:
        assert f"({_rel(page)})" in readme or f"({_rel(page)}#" in readme, (
            f"README does not link {_rel(page)}"
        )


def test_parameter_table_matches_schema():
    sys.path.insert(0, str(REPO / "tools"))
    from update_docs_params import PAGE, rendered

    text = PAGE.read_text()
    assert rendered(text) == text, "run: python tools/update_docs_params.py"


def test_two_commands_on_a_fresh_machine():
    readme = TEXT[README]
    assert "make demo" in readme and "make test" in readme
    makefile = (REPO / "Makefile").read_text()
    assert re.search(r"^demo: setup$", makefile, re.M)
    assert re.search(r"^test: setup lint$", makefile, re.M)  # lints first, then the suite
    lint = re.search(r"^lint: setup\n((?:\t.*\n)+)", makefile, re.M)
    assert lint and all(c in lint.group(1) for c in ("ruff check", "ruff format --check", "mypy"))
    ci = (REPO / ".ci" / "run").read_text()
    assert "make test" in ci


def test_documented_make_targets_exist():
    makefile = (REPO / "Makefile").read_text()
    targets = set(re.findall(r"^([\w-]+):", makefile, re.M))
    for name in set(re.findall(r"`make ([\w-]+)", ALL)):
        assert name in targets, f"docs mention make {name}"


def test_documented_subcommands_exist():
    from wifi_loop_closure.cli.main import SUBCOMMANDS

    for name in set(re.findall(r"wifi-lc ([a-z][\w-]*[a-z])", ALL)):
        assert name in SUBCOMMANDS, f"docs mention wifi-lc {name}"


def test_documented_executables_exist():
    setup_py = (REPO / "setup.py").read_text()
    for name in set(re.findall(r"ros2 run wifi_loop_closure ([\w-]+)", ALL)):
        assert re.search(rf'"{re.escape(name)} = ', setup_py), name


FILE_SUFFIXES = {"py", "md", "yaml", "json", "csv", "txt", "db", "png", "tum", "g2o", "launch"}


def test_documented_parameters_exist():
    from wifi_loop_closure.params import SCHEMA

    names = {p.name for p in SCHEMA}
    sections = {p.section for p in SCHEMA}
    for page, text in TEXT.items():
        for token in re.findall(r"`([a-z_]+\.[a-z_0-9]+)(?::[^`]*)?`", text):
            section, key = token.split(".", 1)
            if section in sections and key not in FILE_SUFFIXES:
                assert token in names, f"{_rel(page)} names parameter {token}, not in the schema"


def _anchor(heading: str) -> str:
    # GitHub's rule: lower case, drop punctuation except '-' and '_', spaces become '-'
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(text: str) -> set[str]:
    out, fence = set(), False
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and (m := re.match(r"#+ (.*)", line)):
            out.add(_anchor(m.group(1)))
    return out


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_links_resolve(page):
    for target in re.findall(r"\]\(([^)\s]+)\)", TEXT[page]):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{_rel(page)} links {target}: no such file"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest.read_text()), (
                f"{_rel(page)} links {target}: no such heading"
            )
