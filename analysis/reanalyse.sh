#!/usr/bin/env bash
# Run the analysis notebook again on committed results folders alone, after a change to the
# analysis, and say so in each folder's COMMANDS.md (commit and command line).
#   analysis/reanalyse.sh analysis/results/<study> [analysis/results/<study> ...]
# The folder keeps every run's records (episodes/, trajectories/, maps/), so its tables and
# figures are rebuilt from them without the runs tree; the runs themselves are untouched.
# A later analysis/reproduce.sh into the folder writes COMMANDS.md afresh.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -eq 0 ]; then
  echo "usage: analysis/reanalyse.sh analysis/results/<study> [...]" >&2
  exit 2
fi
# the code the tables come from: results folders written by an earlier pass do not count
commit="$(python -m mapexplore.host --commit)"
for out in "$@"; do
  if [ ! -f "${out}/runs.csv" ] || [ ! -d "${out}/episodes" ]; then
    echo "error: ${out} is not a results folder (no runs.csv and episodes/)" >&2
    exit 2
  fi
  python -m mapexplore.analysis "${out}" --out "${out}"
  rm -f "${out}/report.ipynb"  # as in reproduce.sh: the tables and PNGs are the results
  {
    echo
    echo "Analysed again from this folder's records alone at ${commit}:"
    echo
    echo '```'
    echo "python -m mapexplore.analysis ${out} --out ${out}"
    echo '```'
  } >> "${out}/COMMANDS.md"
  echo "analysed again: ${out}"
done
