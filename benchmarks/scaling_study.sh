#!/usr/bin/env bash
# The scaling study of docs/results.md ("Does GN-MADDPG scale better than MADDPG?"): DDPG, MADDPG
# and GN-MADDPG on Cooperative Navigation (torch backend) from 3 to 100 agents, one `marl-gn train`
# run folder per (N, row, seed) under runs/scaling/. The same grids run with `marl-gn sweep` (the
# commands are in docs/results.md); this script is the loop that was measured, with parts that
# can run side by side (one per core) and skip what is finished.
#
# Usage: bash benchmarks/scaling_study.sh PART ...
#   small N FRAMES   ddpg, maddpg, gn_maddpg (joint) and gn_maddpg with the frozen action-
#                    prediction embedding (its expert: the MADDPG run of the same seed), SEEDS
#   sweep N FRAMES LAUNCHER   the same rows, the first three as one `marl-gn sweep` grid through
#                    LAUNCHER (submitit_local: every run a submitit job, all at once, as on SLURM)
#   local N FRAMES   gn_maddpg, policy_obs local, k-NN embedding (k = 4), seed 0
#   maddpg N FRAMES  maddpg alone, seed 0 (N = 30: as far as its time allows)
#   transfer RUN     evaluate RUN (a local-observation policy) at N = 3 ... 100
#   collect DEST     copy the runs' data (recipes, metrics, sweep summaries; no checkpoints) to DEST
set -euo pipefail
MARL_GN=${MARL_GN:-.venv/bin/marl-gn}
ROOT=${ROOT:-runs/scaling}
SEEDS=${SEEDS:-"0 1 2"}
common=(threads=1 logger.console=false)

train() {  # train DIR RECIPE OVERRIDES...; DONE on success, a failed run kept and marked FAILED
  local dir=$1; shift
  if [[ -f $dir/DONE ]]; then echo "done: $dir"; return; fi
  if [[ -f $dir/FAILED ]]; then echo "failed before: $dir"; return; fi
  rm -rf "$dir"
  echo "$(date +%T) train $dir"
  if "$MARL_GN" train "$@" "${common[@]}" "run.dir=$dir" --no-progress > /dev/null; then
    touch "$dir/DONE"
  else
    echo "$(date +%T) failed: $dir"; mkdir -p "$dir"; touch "$dir/FAILED"
  fi
}

schedule() {  # the quickstart's schedule at N agents and FRAMES frames
  local n=$1 frames=$2
  echo "env.num_agents=$n" "control.total_frames=$frames" \
    "control.eval.every_frames=$(( frames / 10 ))" \
    "control.exploration.annealing_frames=$(( frames * 6 / 10 ))" \
    "control.checkpoint.every_frames=$frames"
}

large() {  # replay and checkpoint sizes for N >= 30 (482.6 KiB per transition at N = 100)
  local n=$1
  if (( n >= 100 )); then echo "control.replay.size=20000 control.checkpoint.save_buffer=false"
  else echo "control.replay.size=50000 control.checkpoint.save_buffer=false"; fi
}

small() {  # small N FRAMES
  local n=$1 frames=$2 dir=$ROOT/n$1
  # shellcheck disable=SC2046
  for seed in $SEEDS; do
    for algo in ddpg maddpg gn_maddpg; do
      train "$dir/$algo/seed$seed" spread_paper "control.algorithm=$algo" "seed=$seed" \
        $(schedule "$n" "$frames")
    done
    train "$dir/gn_action/seed$seed" spread_gn_maddpg_pretrained_action "seed=$seed" \
      $(schedule "$n" "$frames") "control.embedding.pretrain.expert=null" \
      "control.embedding.pretrain.overrides=[predict.policy=checkpoint,predict.expert=$dir/maddpg/seed$seed]"
  done
}

sweep() {  # sweep N FRAMES LAUNCHER
  local n=$1 frames=$2 dir=$ROOT/n$1/sweep
  if [[ ! -f $dir/summary.csv ]]; then
    # shellcheck disable=SC2046
    "$MARL_GN" sweep spread_paper --seeds "$(tr -s ' ' , <<< "$SEEDS")" \
      control.algorithm=ddpg,maddpg,gn_maddpg $(schedule "$n" "$frames") "${common[@]}" \
      --launcher "$3" --dir "$dir"
  fi
  # shellcheck disable=SC2046
  for seed in $SEEDS; do
    train "$ROOT/n$n/gn_action/seed$seed" spread_gn_maddpg_pretrained_action "seed=$seed" \
      $(schedule "$n" "$frames") "control.embedding.pretrain.expert=null" \
      "control.embedding.pretrain.overrides=[predict.policy=checkpoint,predict.expert=$dir/control.algorithm=maddpg/seed$seed]"
  done
}

local_gn() {  # local N FRAMES
  # shellcheck disable=SC2046
  train "$ROOT/n$1/gn_local_knn4/seed0" spread_paper control.algorithm=gn_maddpg seed=0 \
    control.policy_obs=local control.embedding.graph=knn control.embedding.k=4 \
    $(schedule "$1" "$2") $( (( $1 >= 30 )) && large "$1")
}

maddpg_only() {  # maddpg N FRAMES
  # shellcheck disable=SC2046
  train "$ROOT/n$1/maddpg/seed0" spread_paper control.algorithm=maddpg seed=0 \
    $(schedule "$1" "$2") $( (( $1 >= 30 )) && large "$1")
}

transfer() {  # transfer RUN: its policy at every N, 100 episodes each
  local run=$1
  for n in 3 6 10 30 100; do
    echo "N = $n"
    "$MARL_GN" evaluate "$run" --num-agents "$n" --episodes 100 || echo "N = $n failed"
  done
}

collect() {  # collect DEST
  (cd "$ROOT" && find . -path ./.submitit -prune -o -path '*/.submitit' -prune -o -type f \
    \( -name metrics.csv -o -name recipe.yaml -o -name stage.yaml -o -name job.yaml \
    -o -name 'summary.*' -o -name sweep.yaml -o -name FAILED \) -print) |
    while read -r f; do mkdir -p "$1/$(dirname "$f")"; cp "$ROOT/$f" "$1/$f"; done
}

while (( $# )); do
  case $1 in
    small) small "$2" "$3"; shift 3 ;;
    sweep) sweep "$2" "$3" "$4"; shift 4 ;;
    local) local_gn "$2" "$3"; shift 3 ;;
    maddpg) maddpg_only "$2" "$3"; shift 3 ;;
    transfer) transfer "$2"; shift 2 ;;
    collect) collect "$2"; shift 2 ;;
    *) echo "unknown part: $1" >&2; exit 2 ;;
  esac
done
