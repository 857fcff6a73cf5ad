#!/usr/bin/env bash
# Rerun a study and turn its sweep into the committed results under analysis/results/<study>/.
#   analysis/reproduce.sh STUDY BUDGET [extra Hydra overrides...]
# e.g. analysis/reproduce.sh reward_comparison short env.floorplan=maze
# Runs the sweep (two jobs at a time with the joblib launcher; a rerun finishes what is
# missing), then the analysis notebook on it, and records the command lines and the commit.
# A study run in pieces (say one seed per invocation) keeps every invocation's command line
# and wall time in COMMANDS.md. The results folder keeps each run's records, and the analysis
# reads it together with the sweep folder, so a piece run on a machine without the earlier
# pieces' runs/ still adds to one set of results (a run in the sweep folder wins over its
# earlier copy). OUT=DIR writes the results elsewhere (default: by study); SWEEP=DIR puts the
# sweep folder elsewhere (default: runs/sweeps/<study>/<budget>).
# JOBS=N runs N jobs at a time (default 2), each with cores / N torch threads unless a
# threads=K override is given; the thread count changes a run's float sums, so pass threads=1
# with JOBS=1 on a 2-core machine to repeat the runs of a JOBS=2 sweep there.
set -euo pipefail
cd "$(dirname "$0")/.."
study=$1 budget=$2
shift 2
sweep="${SWEEP:-runs/sweeps/${study}/${budget}}"
out="${OUT:-analysis/results/${study}}"
jobs=${JOBS:-2}
if [ -f "${out}/COMMANDS.md" ] && ! grep -q -- "budget=${budget} " "${out}/COMMANDS.md"; then
  echo "error: ${out} holds results of another budget (see its COMMANDS.md);" \
       "set OUT=analysis/results/${study}_${budget} to keep both" >&2
  exit 2
fi
cmd=(python -m mapexplore "+experiment=${study}" "budget=${budget}" hydra/launcher=joblib
     "hydra.launcher.n_jobs=${jobs}" "$@")
if [ -n "${SWEEP:-}" ]; then cmd+=("hydra.sweep.dir=${sweep}"); fi
cmd+=(-m)
start=$(date +%s)
started_at=$(git rev-parse HEAD)
"${cmd[@]}" || echo "some jobs failed: see ${sweep}/sweep_index.csv"
end=$(date +%s)
mkdir -p "${sweep}" "${out}"
# the host too (CPU name, family and model, torch's kernel level): the same seed gives the
# same run on one kind of CPU, not across kinds
host=$(python -m mapexplore.host)
printf '%s\t%s\t%s\t%s\n' "${started_at}" "$((end - start))" "${cmd[*]}" "${host}" >> "${out}/invocations.tsv"
earlier=()
if [ -f "${out}/runs.csv" ]; then earlier=("${out}"); fi
python -m mapexplore.analysis "${sweep}" "${earlier[@]}" --out "${out}"
# the sweep's job index, its rows added to (or replacing) those of earlier pieces; written
# again from the jobs' status files, as Hydra's end-of-sweep callback does not run when a
# launcher worker dies (killed, out of memory)
python - "${sweep}" "${out}/sweep_index.csv" <<'PY'
import sys
from pathlib import Path

import pandas as pd

from mapexplore.sweeps import INDEX_FILE, job_dirs, write_index

sweep, kept = map(Path, sys.argv[1:])
if job_dirs(sweep):
    write_index(sweep)
new = sweep / INDEX_FILE
frames = [pd.read_csv(p) for p in (kept, new) if p.is_file()]
if frames:
    index = pd.concat(frames).drop_duplicates("job_dir", keep="last").sort_values("job_dir")
    index.to_csv(kept, index=False)
PY
rm -f "${out}/report.ipynb"  # the executed notebook is large; the tables and PNGs are the results
{
  echo "# How these results were made"
  echo
  # uncommitted code, that is: the results this script has just written do not count
  echo "commit: sweep started at ${started_at}, analysed at $(python -m mapexplore.host --commit)"
  echo "machine: $(uname -m), $(nproc) cores; $(python -c 'import torch; print("torch", torch.__version__)')"
  echo "grid: $(($(wc -l < "${out}/sweep_index.csv") - 1)) jobs, ${jobs} at a time (jobs completed by an earlier invocation are skipped; each run's own training time is in runs.csv)"
  echo
  echo "Invocations, in order (commit they started at, sweep wall time, host where recorded):"
  echo
  while IFS=$'\t' read -r commit secs line host; do
    echo "- ${commit:0:7}, ${secs} s${host:+ on ${host}}: \`${line}\`"
  done < "${out}/invocations.tsv"
  echo
  echo "Then the analysis of the sweep folder with the earlier pieces' records:"
  echo
  echo '```'
  echo "python -m mapexplore.analysis ${sweep} ${earlier[*]} --out ${out}"
  echo '```'
} > "${out}/COMMANDS.md"
echo "results in ${out}"
