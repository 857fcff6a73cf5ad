#!/usr/bin/env bash
# Does this host repeat the committed runs of two seeds that trained on hosts of one CPU name?
#   analysis/repeats.sh
# The DRQN baseline's seed 0 trained at 176k frames (ddpg_vs_drqn_thesis_176k) and at 400k
# (ddpg_vs_drqn_thesis) on hosts both named AMD EPYC, and the two runs part at their first
# learning updates, while the DDPG baseline's seed 0 is one run at both budgets. Each check
# trains a run again for its first training episodes (python -m mapexplore.repeat) with the
# CPU kernels as they are and with oneDNN's (or all three libraries') capped at AVX2, as on an
# AVX2-only CPU, and adds its verdict to analysis/results/repeats/repeats.csv (a fresh file
# each time). About 10-15 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=analysis/results/repeats
csv="${out}/repeats.csv"
mkdir -p "${out}"
rm -f "${csv}"
drqn=(+experiment=ddpg_vs_drqn method=drqn_baseline seed=0 threads=1)
ddpg=(+experiment=ddpg_vs_drqn method=ddpg_baseline seed=0 threads=1)
r176=analysis/results/ddpg_vs_drqn_thesis_176k/episodes
r400=analysis/results/ddpg_vs_drqn_thesis/episodes
avx2=(ATEN_CPU_CAPABILITY=avx2 MKL_ENABLE_INSTRUCTIONS=AVX2 ONEDNN_MAX_CPU_ISA=AVX2)
check() {  # check "VAR=VALUE ..." RECORD EPISODES OVERRIDES...
  local caps=$1 record=$2 episodes=$3
  shift 3
  # shellcheck disable=SC2086  # the caps are words on purpose
  env ${caps} python -m mapexplore.repeat "${record}" --episodes "${episodes}" --out "${csv}" \
    -- "$@"
}
check "" "${r176}/method-drqn_baseline_seed-0.csv" 8 "${drqn[@]}" budget=thesis_176k
check "ONEDNN_MAX_CPU_ISA=AVX2" "${r176}/method-drqn_baseline_seed-0.csv" 8 "${drqn[@]}" budget=thesis_176k
check "" "${r400}/method-drqn_baseline_seed-0.csv" 8 "${drqn[@]}" budget=thesis
check "ONEDNN_MAX_CPU_ISA=AVX2" "${r400}/method-drqn_baseline_seed-0.csv" 8 "${drqn[@]}" budget=thesis
check "" "${r176}/method-ddpg_baseline_seed-0.csv" 16 "${ddpg[@]}" budget=thesis_176k
check "${avx2[*]}" "${r176}/method-ddpg_baseline_seed-0.csv" 16 "${ddpg[@]}" budget=thesis_176k
{
  echo "# How these results were made"
  echo
  echo "\`analysis/repeats.sh\` at $(python -m mapexplore.host --commit),"
  echo "on $(python -m mapexplore.host). Each row of \`repeats.csv\` is one"
  echo "\`python -m mapexplore.repeat\` of the script, with its overrides and kernel caps."
} > "${out}/COMMANDS.md"
echo "results in ${out}"
