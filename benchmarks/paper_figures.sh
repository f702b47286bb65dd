#!/usr/bin/env bash
# The training runs behind docs/results.md (paper Fig. 4 and 6 at this machine's budget), one
# `marl-gn train` run folder per (setting, seed) under runs/results/. The same grids run with
# `marl-gn sweep` (see docs/results.md); this script is the sequential loop that was measured.
#
# Usage: bash benchmarks/paper_figures.sh [fig6_n3|fig4|fig6_n10|fig6_pipeline ...]
#        (default: fig6_n3 fig4 fig6_n10; fig6_pipeline is the paper's method, issue 12: openai's
#        MADDPG actor update, clean seeds, and the two pretrained embeddings, two runs at a time)
set -euo pipefail
MARL_GN=${MARL_GN:-.venv/bin/marl-gn}
ROOT=${ROOT:-runs/results}
SEEDS=${SEEDS:-"0 1 2"}
# The quickstart's schedule (8 environments, 8 updates per 200 frames, batch 512), shortened.
SHORT="env.num_envs=8 control.frames_per_batch=200 control.updates_per_batch=8 control.batch_size=512
 control.warmup_frames=5000 control.replay.size=200000 control.eval.episodes=20 logger.console=false"

train() {  # train DIR RECIPE OVERRIDES...; a run that fails (non-finite loss) is kept, marked
  local dir=$1; shift
  if [[ -f $dir/learning_curve.png ]]; then echo "done: $dir"; return; fi
  if [[ -f $dir/FAILED ]]; then echo "failed before: $dir"; return; fi
  rm -rf "$dir"
  echo "$(date +%T) train $dir"
  "$MARL_GN" train "$@" "run.dir=$dir" --no-progress > /dev/null ||
    { echo "$(date +%T) failed: $dir"; touch "$dir/FAILED"; }
}

fig6() {  # fig6 N FRAMES EVAL_EVERY
  for seed in $SEEDS; do
    for algo in ddpg maddpg gn_maddpg; do
      train "$ROOT/fig6_n$1/$algo/seed$seed" spread_paper "control.algorithm=$algo" "env.num_agents=$1" \
        "seed=$seed" "control.total_frames=$2" "control.eval.every_frames=$3" \
        "control.exploration.annealing_frames=$(( $2 * 6 / 10 ))" "control.checkpoint.every_frames=$2"
    done
  done
}

fig4() {
  for seed in $SEEDS; do
    for task in simple_speaker_listener simple_push simple_adversary simple_tag; do
      # shellcheck disable=SC2086
      train "$ROOT/fig4/$task/seed$seed" "maddpg_${task#simple_}" $SHORT "seed=$seed" \
        control.total_frames=100000 control.eval.every_frames=10000 \
        control.exploration.annealing_frames=60000 control.checkpoint.every_frames=100000
    done
  done
}

fig6_pipeline() {  # the N = 3 comparison with the pretrained embeddings, 2 runs at a time
  local frames=150000 dir=$ROOT/fig6_pipeline
  local common=("env.num_agents=3" "control.total_frames=$frames" "control.eval.every_frames=10000"
    "control.exploration.annealing_frames=$(( frames * 6 / 10 ))" "control.checkpoint.every_frames=$frames"
    "threads=1" "logger.console=false")
  for seed in $SEEDS; do
    for algo in ddpg maddpg gn_maddpg; do
      train "$dir/$algo/seed$seed" spread_paper "control.algorithm=$algo" "seed=$seed" "${common[@]}" \
        "control.embedding.lr=null" &
      (( $(jobs -rp | wc -l) < 2 )) || wait -n
    done
    train "$dir/gn_state/seed$seed" spread_gn_maddpg_pretrained_state "seed=$seed" "${common[@]}" &
    (( $(jobs -rp | wc -l) < 2 )) || wait -n
    train "$dir/gn_maddpg_lr1e-3/seed$seed" spread_paper "control.algorithm=gn_maddpg" "seed=$seed" \
      "${common[@]}" "control.embedding.lr=0.001" &
    (( $(jobs -rp | wc -l) < 2 )) || wait -n
  done
  wait
  for seed in $SEEDS; do  # the expert of action prediction: the MADDPG run of the same seed
    train "$dir/gn_action/seed$seed" spread_gn_maddpg_pretrained_action "seed=$seed" "${common[@]}" \
      "control.embedding.pretrain.expert=null" \
      "control.embedding.pretrain.overrides=[predict.policy=checkpoint,predict.expert=$dir/maddpg/seed$seed]" &
    (( $(jobs -rp | wc -l) < 2 )) || wait -n
  done
  wait
}

for what in "${@:-fig6_n3 fig4 fig6_n10}"; do
  for w in $what; do
    case $w in
      fig6_n3) fig6 3 150000 10000 ;;
      fig6_n10) fig6 10 100000 10000 ;;
      fig4) fig4 ;;
      fig6_pipeline) fig6_pipeline ;;
      *) echo "unknown: $w" >&2; exit 2 ;;
    esac
  done
done
