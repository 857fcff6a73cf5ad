#!/usr/bin/env bash
# Rerun a study and turn its sweep into the committed results under analysis/results/<study>/.
#   analysis/reproduce.sh STUDY BUDGET [extra Hydra overrides...]
# e.g. analysis/reproduce.sh reward_comparison short env.floorplan=maze
# Runs the sweep (two jobs at a time with the joblib launcher; a rerun finishes what is
# missing), then the analysis notebook on it, and records the command lines and the commit.
# A study run in pieces (say one seed per invocation) keeps every invocation's command line
# and wall time in COMMANDS.md. OUT=DIR writes the results elsewhere (default: by study).
set -euo pipefail
cd "$(dirname "$0")/.."
study=$1 budget=$2
shift 2
sweep="runs/sweeps/${study}/${budget}"
out="${OUT:-analysis/results/${study}}"
jobs=${JOBS:-2}
if [ -f "${out}/COMMANDS.md" ] && ! grep -q -- "budget=${budget} " "${out}/COMMANDS.md"; then
  echo "error: ${out} holds results of another budget (see its COMMANDS.md);" \
       "set OUT=analysis/results/${study}_${budget} to keep both" >&2
  exit 2
fi
cmd=(python -m mapexplore "+experiment=${study}" "budget=${budget}" hydra/launcher=joblib
     "hydra.launcher.n_jobs=${jobs}" "$@" -m)
start=$(date +%s)
started_at=$(git rev-parse HEAD)
"${cmd[@]}" || echo "some jobs failed: see ${sweep}/sweep_index.csv"
end=$(date +%s)
mkdir -p "${sweep}"
printf '%s\t%s\t%s\n' "${started_at}" "$((end - start))" "${cmd[*]}" >> "${sweep}/invocations.tsv"
python -m mapexplore.analysis "${sweep}" --out "${out}"
cp "${sweep}/sweep_index.csv" "${out}/sweep_index.csv"
# each run's episode rows too (a few hundred rows per run), so a run can be checked against
# another without the sweep folder
mkdir -p "${out}/episodes"
for job in "${sweep}"/*/; do
  if [ -f "${job}episodes.csv" ]; then
    cp "${job}episodes.csv" "${out}/episodes/$(basename "${job}" | tr ',=' '_-').csv"
  fi
done
rm -f "${out}/report.ipynb"  # the executed notebook is large; the tables and PNGs are the results
{
  echo "# How these results were made"
  echo
  echo "commit: sweep started at ${started_at}, analysed at $(git rev-parse HEAD)$(git diff --quiet || echo ' (with uncommitted changes)')"
  echo "machine: $(uname -m), $(nproc) cores; $(python -c 'import torch; print("torch", torch.__version__)')"
  echo "grid: $(($(wc -l < "${sweep}/sweep_index.csv") - 1)) jobs in the sweep folder, ${jobs} at a time (jobs completed by an earlier invocation are skipped; each run's own training time is in runs.csv)"
  echo
  echo "Invocations, in order (commit they started at, sweep wall time):"
  echo
  while IFS=$'\t' read -r commit secs line; do
    echo "- ${commit:0:7}, ${secs} s: \`${line}\`"
  done < "${sweep}/invocations.tsv"
  echo
  echo "Then the analysis of the whole sweep folder:"
  echo
  echo '```'
  echo "python -m mapexplore.analysis ${sweep} --out ${out}"
  echo '```'
} > "${out}/COMMANDS.md"
echo "results in ${out}"
