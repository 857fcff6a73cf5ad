"""Assemble ``analysis/REPRODUCTION.md`` from its template and the committed results.

``{{study/table}}`` in ``REPRODUCTION.template.md`` becomes the table
``analysis/results/<study>/<table>.csv`` in Markdown; ``{{study/table|col,col,...}}`` keeps
only those columns. So every number in the report comes from a results file, and the files
come from ``analysis/reproduce.sh``. Run: ``python analysis/build_reproduction.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from mapexplore.analysis.tables import to_markdown

HERE = Path(__file__).resolve().parent
PATTERN = re.compile(r"\{\{([\w/.-]+)(?:\|([\w,]+))?\}\}")


def render(match: re.Match) -> str:
    path = HERE / "results" / f"{match.group(1)}.csv"
    if not path.is_file():
        return f"*(no results yet: `{path.relative_to(HERE.parent)}` is missing)*\n"
    table = pd.read_csv(path)
    if match.group(2):
        table = table[[c for c in match.group(2).split(",") if c in table.columns]]
    return to_markdown(table)


def main() -> None:
    text = (HERE / "REPRODUCTION.template.md").read_text()
    (HERE / "REPRODUCTION.md").write_text(PATTERN.sub(render, text))
    print(f"wrote {HERE / 'REPRODUCTION.md'}")


if __name__ == "__main__":
    main()
