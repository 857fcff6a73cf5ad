"""The reproduction report: built from the results, every number read from a file."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from mapexplore.analysis import report

ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"


def _builder():
    spec = importlib.util.spec_from_file_location(
        "build_reproduction", ANALYSIS / "build_reproduction.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_report_and_study_pages_are_what_the_results_give():
    pages = _builder().build()
    main = pages[ANALYSIS / "REPRODUCTION.md"]
    assert "{{" not in main and len(main.encode()) <= 25_000
    assert not re.search(r"\bround \d", main)
    for path, text in pages.items():
        assert path.read_text() == text, (
            f"{path} is stale: run python analysis/build_reproduction.py"
        )


def test_the_template_types_no_number_and_the_check_can_fail():
    assert report.typed_numbers((ANALYSIS / "REPRODUCTION.template.md").read_text()) == []
    assert report.typed_numbers("curiosity maps 0.93 of maze (Table 5.1, `k=0.8`)") == ["0.93"]


def _findings_rows(text: str) -> list[list[str]]:
    block = text.split("## Findings at the thesis's budget", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in block.splitlines() if r.startswith("| ") and "---" not in r]
    return [[c.strip() for c in r.strip("|").split(" | ")] for r in rows[1:]]


def test_every_findings_cell_links_to_the_file_it_comes_from():
    main = (ANALYSIS / "REPRODUCTION.md").read_text()
    rows = _findings_rows(main)
    assert len(rows) == len(report.findings(ANALYSIS / "results"))
    for claim, ref, ours, verdict in rows:
        thesis_file = re.fullmatch(r"\[.+\]\(([^)]+)\)", ref)
        assert thesis_file and (ANALYSIS / thesis_file.group(1)).is_file(), claim
        source = re.fullmatch(r"\[.+\]\(([^)]+)\)", ours)
        page = re.fullmatch(
            r"\[(holds|in direction only|does not hold|not settled)\]\(([^)]+)\)", verdict
        )
        assert source and (ANALYSIS / source.group(1)).exists(), claim
        assert page and (ANALYSIS / page.group(2)).is_file(), claim


def test_a_number_in_the_findings_moves_with_its_results_file(tmp_path):
    results = tmp_path / "results"
    for study in (
        "reward_comparison_thesis",
        "reward_comparison_thesis_stop",
        "generalization_thesis_stop",
        "random_start_thesis",
        "ddpg_vs_drqn_thesis",
    ):
        shutil.copytree(ANALYSIS / "results" / study, results / study)

    def frontier_row() -> str:
        rows = report.findings_table(results).splitlines()
        return next(line for line in rows if line.startswith("| frontier"))

    before = frontier_row()
    runs = results / "reward_comparison_thesis" / "runs.csv"
    table = pd.read_csv(runs)
    table.loc[table.method == "frontier", "eval_map_completeness"] = 0.5
    table.to_csv(runs, index=False)
    assert "0.500" not in before and "0.500 (range 0.500–0.500)" in frontier_row()


def test_spread_is_a_range_below_five_seeds_and_an_interval_from_five():
    assert report.spread([0.2, 0.4, 0.6]) == "0.400 (range 0.200–0.600)"
    five = report.spread([0.2, 0.3, 0.4, 0.5, 0.6])
    assert five.startswith("0.400 (95 % CI ") and "range" not in five
    assert report.spread([]) == "—" and report.spread([0.25]) == "0.250"


def test_seeds_placeholder_of_a_plan_without_runs_is_a_clear_error():
    results = ANALYSIS / "results"
    assert report._seeds(results, "reward_comparison_thesis:maze") == "5"
    with pytest.raises(SystemExit, match=r"seeds:reward_comparison_thesis:nowhere.*no learning"):
        report._seeds(results, "reward_comparison_thesis:nowhere")
