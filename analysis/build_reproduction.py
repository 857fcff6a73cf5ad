"""Assemble ``analysis/REPRODUCTION.md`` from its template and the committed results.

``{{study/table}}`` in ``REPRODUCTION.template.md`` becomes the table
``analysis/results/<study>/<table>.csv`` in Markdown; ``{{study/table|col,col,...}}`` keeps
only those columns, and ``{{study/table?col=value|...}}`` only the rows whose ``col`` is
``value`` (say ``?trained_on=maze`` for one plan of a study run on two). So every number in
the report comes from a results file, and the files come from ``analysis/reproduce.sh``.
Run: ``python analysis/build_reproduction.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from mapexplore.analysis.tables import to_markdown

HERE = Path(__file__).resolve().parent
PATTERN = re.compile(r"\{\{([\w/.-]+)(?:\?(\w+)=([\w.-]+))?(?:\|([\w,]+))?\}\}")


def render(match: re.Match, results: Path) -> str:
    path = results / f"{match.group(1)}.csv"
    if not path.is_file():
        shown = path.relative_to(HERE.parent) if path.is_relative_to(HERE.parent) else path
        return f"*(no results yet: `{shown}` is missing)*\n"
    table = pd.read_csv(path)
    _, key, value, columns = match.groups()
    if key:
        if key not in table.columns:
            raise SystemExit(f"error: {path} has no column {key} to select rows by")
        table = table[table[key].astype(str) == value]
        if table.empty:
            return f"*(no results yet: no row of `{path.name}` has {key} = {value})*\n"
    if columns:
        columns = columns.split(",")
        unknown = [c for c in columns if c not in table.columns]
        if unknown:
            raise SystemExit(f"error: {path} has no column(s) {', '.join(unknown)}")
        table = table[columns]
    return to_markdown(table)


def build(
    template: Path = HERE / "REPRODUCTION.template.md", results: Path = HERE / "results"
) -> str:
    """The report's text: the template with each placeholder replaced by its table."""
    return PATTERN.sub(lambda m: render(m, results), template.read_text())


def main() -> None:
    report = HERE / "REPRODUCTION.md"
    report.write_text(build())
    print(f"wrote {report}")


if __name__ == "__main__":
    main()
