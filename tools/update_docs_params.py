"""Rewrite the parameter table of docs/parameters.md from the schema (test/test_docs.py checks
it)."""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wifi_loop_closure.params import markdown_table  # noqa: E402

BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"
PAGE = REPO / "docs" / "parameters.md"


def rendered(text: str) -> str:
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{markdown_table()}\n{END}{tail}"


def main() -> int:
    text = PAGE.read_text()
    new = rendered(text)
    if new != text:
        PAGE.write_text(new)
        print(f"{PAGE.relative_to(REPO)}: parameter table updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
