"""The README and docs/: links that resolve, short paragraphs, the front door's size, the
Quickstart that CI runs, and results cells that come from the results files."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
MAX_WORDS = 120


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _paragraphs(text: str):
    block, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
            if block:
                yield " ".join(block)
            block = []
            continue
        if fenced:
            continue
        blank = not line.strip() or line.startswith(("#", "|"))
        item = re.match(r"\s*([*-]|\d+\.)\s", line)
        if (blank or item) and block:
            yield " ".join(block)
            block = []
        if not blank:
            block.append(line.strip())
    if block:
        yield " ".join(block)


def test_docs_exist():
    names = {p.name for p in PAGES}
    for page in ("floorplans", "env", "rewards", "training", "evaluation", "studies", "slam",
                 "analysis", "speed", "architecture"):  # fmt: skip
        assert f"{page}.md" in names, page


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_link_resolves(page):
    for target in LINK.findall(page.read_text()):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.name}: {target} does not exist"
        if anchor and dest.suffix == ".md":
            headings = [h.lstrip("#").strip() for h in dest.read_text().splitlines()
                        if h.startswith("#")]  # fmt: skip
            assert anchor in {_anchor(h) for h in headings}, f"{page.name}: no #{anchor}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_paragraph_over_about_120_words(page):
    long = [p[:60] for p in _paragraphs(page.read_text()) if len(p.split()) > MAX_WORDS]
    assert not long, f"{page.name}: paragraphs over {MAX_WORDS} words: {long}"


def test_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) <= 10_000
    commands = re.search(r"## Quickstart.*?```bash\n(.*?)```", text, re.S).group(1).splitlines()
    assert len(commands) == 2
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[1] in ci  # CI runs the README's test command, as written


def _cell(runs: pd.DataFrame) -> str:
    """``mean (min–max), at C/episodes`` of the final tests of ``runs``."""
    c = runs["eval_map_completeness"]
    at = int(round((runs["eval_success_rate"] * runs["eval_episodes"]).sum()))
    return f"{c.mean():.3f} ({c.min():.3f}–{c.max():.3f}), {at}/{int(runs['eval_episodes'].sum())}"


def test_readme_results_come_from_the_results_files():
    """Each cell of the README's maze table is the mean (min–max) completeness and the test
    episodes at C of the seeds in the study's runs.csv: at 400k frames, and stopped at
    convergence."""
    text = (ROOT / "README.md").read_text()
    results = ROOT / "analysis" / "results"
    studies = [results / "reward_comparison_thesis", results / "reward_comparison_thesis_stop"]
    checked = 0
    for study in studies:
        runs = pd.read_csv(study / "runs.csv")
        for method, group in runs[runs["trained_on"] == "maze"].groupby("method"):
            row = re.search(rf"^\| `{method}` \|.*$", text, re.M)
            assert row, method
            assert _cell(group) in row.group(0), (study.name, method, _cell(group))
            checked += 1
    assert checked == 8


def _board_cells(r) -> dict[str, str]:
    """A README leaderboard row's cells of one family, from a row of leaderboard.csv."""
    ratio = (
        "—"
        if pd.isna(r.path_ratio)
        else (f"{r.path_ratio:.3f} ({r.ratio_ci_low:.3f}–{r.ratio_ci_high:.3f})")
    )
    path = "—" if pd.isna(r.mean_path_to_c_m) else f"{r.mean_path_to_c_m:.1f}"
    at = int(round(r.success_rate * r.plans))
    return {f"{r.family} at C": f"{at}/{r.plans}", f"{r.family} path (m)": path,
            f"{r.family} ratio": ratio}  # fmt: skip


def test_readme_leaderboard_comes_from_the_leaderboard():
    """Every row of the README's board is the leaderboard's, cell for cell; the baselines and
    one row at least of each kind of entrant are there, and it says how many it leaves out."""
    text = (ROOT / "README.md").read_text()
    header = re.search(r"^\| entrant \|.* at C \|.*$", text, re.M)
    assert header, "the README's leaderboard table"
    columns = [c.strip() for c in header.group(0).strip("|").split("|")]
    board = pd.read_csv(ROOT / "analysis/results/unseen_plans/leaderboard.csv")
    cells_of_board = {k for r in board.itertuples() for k in _board_cells(r)}
    needed = {k for k in cells_of_board if k.endswith((" at C", " ratio"))}
    assert needed <= set(columns) <= {"entrant"} | cells_of_board, columns
    table = text[header.end() : text.find("\n\n", header.end())]
    shown = set(re.findall(r"^\| `([^`]+)` \|", table, re.M))
    assert shown <= set(board.entrant), shown - set(board.entrant)
    kinds = {"nearest_frontier", "frontier", "wall_follower", "goal_dqn", "reactive", "ddpg"}
    assert all(any(k in e for e in shown) for k in kinds), shown
    left_out = len(set(board.entrant) - shown)
    assert left_out == 0 or f"{left_out} more entrants" in text, left_out
    for r in board[board.entrant.isin(shown)].itertuples():
        row = re.search(rf"^\| `{re.escape(r.entrant)}` \|.*$", table, re.M)
        cells = dict(
            zip(columns, [c.strip() for c in row.group(0).strip("|").split("|")], strict=True)
        )
        for column, cell in _board_cells(r).items():
            if column in cells:
                assert cells[column] == cell, (r.entrant, column, cells[column], cell)
