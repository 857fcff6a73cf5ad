"""Assemble ``analysis/REPRODUCTION.md`` from its template and the committed results.

``{{study/table}}`` in ``REPRODUCTION.template.md`` becomes the table
``analysis/results/<study>/<table>.csv`` in Markdown; ``{{study/table|col,col,...}}`` keeps
only those columns. So every number in the report comes from a results file, and the files
come from ``analysis/reproduce.sh``. Run: ``python analysis/build_reproduction.py``;
``--check`` only says whether the committed report is what the template and results give.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pandas as pd

from mapexplore.analysis.tables import to_markdown

HERE = Path(__file__).resolve().parent
PATTERN = re.compile(r"\{\{([\w/.-]+)(?:\|([\w,]+))?\}\}")


def render(match: re.Match, results: Path) -> str:
    path = results / f"{match.group(1)}.csv"
    if not path.is_file():
        return f"*(no results yet: `analysis/results/{match.group(1)}.csv` is missing)*\n"
    table = pd.read_csv(path)
    if match.group(2):
        columns = match.group(2).split(",")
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    report = HERE / "REPRODUCTION.md"
    text = build()
    if args.check:
        if report.read_text() != text:
            sys.exit(f"{report} is out of date: run python analysis/build_reproduction.py")
        print(f"{report} is up to date")
        return
    report.write_text(text)
    print(f"wrote {report}")


if __name__ == "__main__":
    main()
