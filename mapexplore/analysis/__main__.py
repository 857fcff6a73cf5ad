"""``python -m mapexplore.analysis RUNS... --out DIR [--html]``: run the analysis notebook.

The notebook (``mapexplore/analysis/notebook.py``, jupytext percent format) is converted to
``report.ipynb``, executed headless top to bottom with ``nbclient`` on the given runs
directories, and saved into ``--out`` with its tables and figures; ``--html`` also renders
``report.html`` (``nbconvert``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

NOTEBOOK = Path(__file__).resolve().parent / "notebook.py"


def run_notebook(
    runs: list[Path], out: Path, html: bool = False, notebook: Path = NOTEBOOK, timeout: int = 900
) -> Path:
    """Execute the notebook on ``runs`` into ``out``; return the executed ``.ipynb``."""
    import jupytext
    import nbformat
    from nbclient import NotebookClient

    out.mkdir(parents=True, exist_ok=True)
    nb = jupytext.read(notebook)
    env = {
        "MAPEXPLORE_RUNS": os.pathsep.join(str(Path(p).resolve()) for p in runs),
        "MAPEXPLORE_ANALYSIS_OUT": str(out.resolve()),
    }
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits them
    try:
        NotebookClient(nb, timeout=timeout, kernel_name="python3").execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    path = out / "report.ipynb"
    nbformat.write(nb, path)
    if html:
        from nbconvert import HTMLExporter

        body, _ = HTMLExporter().from_notebook_node(nb)
        (out / "report.html").write_text(body)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m mapexplore.analysis", description=__doc__)
    parser.add_argument("runs", nargs="+", type=Path, help="runs directories")
    parser.add_argument("--out", type=Path, default=Path("analysis/out"))
    parser.add_argument("--html", action="store_true", help="also render report.html")
    args = parser.parse_args(argv)
    from mapexplore.analysis.load import NoRunsError, load_runs

    try:
        load_runs(*args.runs)  # a clear message before starting a kernel
    except NoRunsError as exc:
        sys.exit(f"error: {exc}")
    path = run_notebook(args.runs, args.out, html=args.html)
    print(f"executed {path}" + (f" and {args.out / 'report.html'}" if args.html else ""))


if __name__ == "__main__":
    main()
