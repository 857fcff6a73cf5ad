"""Build the reproduction report from the committed results: ``analysis/REPRODUCTION.md``
(from ``REPRODUCTION.template.md``: the findings table, the protocol, the deviations, the
study lists) and each study's page, ``analysis/results/<study>/README.md``.

Every number on those pages is read from ``analysis/results/`` or ``conf/`` as they are
built (:mod:`mapexplore.analysis.report`); the template types none (tested).
Run: ``python analysis/build_reproduction.py``.
"""

from __future__ import annotations

from pathlib import Path

from mapexplore.analysis import report

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def build(template: Path = HERE / "REPRODUCTION.template.md", results: Path = HERE / "results"):
    """The main page's text and every study page, ``{path: text}``."""
    out = {HERE / "REPRODUCTION.md": report.build(template, results, ROOT)}
    out.update(report.pages(results))
    return out


def main() -> None:
    for path, text in build().items():
        path.write_text(text)
        print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
