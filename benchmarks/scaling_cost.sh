#!/usr/bin/env bash
# Cost of training against N, for sizing the scaling study: ddpg, maddpg and gn_maddpg on
# simple_spread (torch backend), openai/maddpg's update ratio (1 update of 1024 per 100 frames),
# 2,000 warm-up frames then 40 updates. Prints frames/s of collection, seconds per update and
# the seconds per 1,000 frames of training that follow.
#   bash benchmarks/scaling_cost.sh [OUT_DIR] [N ...]        (default: runs/scaling_cost, 3 10 30)
# A run that marl-gn refuses (MADDPG's critic inputs at N = 100 do not fit in memory) is a row
# with the refusal. gn_maddpg above N = 10 uses a k-NN graph (k = 4); the replay buffer holds
# 100,000 transitions (20,000 at N = 100: 482.6 KiB each).
set -euo pipefail
out=${1:-runs/scaling_cost}
shift || true
mkdir -p "$out"
ns=${*:-3 10 30}
marl_gn=${MARL_GN:-marl-gn}
common="env.backend=torch env.num_envs=4 control.total_frames=6000 control.warmup_frames=2000
  control.frames_per_batch=100 control.updates_per_batch=1
  control.eval.every_frames=6000 control.eval.episodes=4 control.checkpoint.every_frames=1000000
  control.log_every_frames=100 threads=1 logger.console=false"
for n in $ns; do
  for algo in ddpg maddpg gn_maddpg; do
    extra=""
    if [ "$algo" = gn_maddpg ] && [ "$n" -gt 10 ]; then
      extra="control.embedding.graph=knn control.embedding.k=4"
    fi
    if [ "$n" -ge 100 ]; then extra="$extra control.replay.size=20000"
    else extra="$extra control.replay.size=100000"; fi
    dir="$out/${algo}_n$n"
    rm -rf "$dir"
    # shellcheck disable=SC2086
    if ! $marl_gn train "${algo}_spread" env.num_agents="$n" $common $extra run.dir="$dir" \
      --no-progress > /dev/null 2> "$out/stderr.txt"; then  # refused: too large for this machine
      if ! grep -q "^marl-gn: error:" "$out/stderr.txt"; then cat "$out/stderr.txt" >&2; exit 1; fi
      mkdir -p "$dir" && grep "^marl-gn: error:" "$out/stderr.txt" > "$dir/REFUSED"
    fi
  done
done
rm -f "$out/stderr.txt"
python3 - "$out" <<'PY'
import csv, sys
from pathlib import Path
print("| N | algorithm | updates | s per update | collection frames/s | s per 1,000 frames |")
print("| --- | --- | --- | --- | --- | --- |")
runs = [p for p in Path(sys.argv[1]).iterdir() if p.is_dir()]
for run in sorted(runs, key=lambda p: (int(p.name.rsplit("_n", 1)[1]), p.name)):
    algo, n = run.name.rsplit("_n", 1)
    if (run / "REFUSED").is_file():
        print(f"| {n} | {algo} | refused: {(run / 'REFUSED').read_text().strip()} | | | |")
        continue
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    last = lambda m: [float(r["value"]) for r in rows if r["metric"] == m][-1]
    upd = [float(r["value"]) for r in rows if r["metric"] == "time/update_s"]
    per_update = sum(upd) / last("train/updates")
    elapsed, frames = last("time/elapsed_s"), 6000
    collect = frames / (elapsed - sum(upd))
    per_k = 1000 / collect + 10 * per_update  # 10 updates per 1,000 frames
    print(f"| {n} | {algo} | {last('train/updates'):.0f} | {per_update:.3f} | {collect:.0f} | {per_k:.1f} |")
PY
