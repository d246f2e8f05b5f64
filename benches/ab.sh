#!/usr/bin/env bash
# Interleaved A/B timing of two momo-data binaries over the whole chain, for refactors that
# must not slow anything down: the same inputs, each step run by A then B (then B then A on
# the next round, so neither always runs on a warm page cache), ROUNDS rounds; prints the
# median wall time of each step for each binary and the ratio B/A.
#
#   benches/ab.sh OLD_BINARY NEW_BINARY [ROUNDS] [WORKDIR]
#
# Inputs (made once by OLD's synth): 10 JPEG ALOHA episodes of 480x640 (one per task-mode
# cell), 10 s each, and the same as ROS 2 MCAP, for the two ingests (to 128x128); for the
# later stages a 200-episode dataset without images (20 per cell, ~18 s each) and 90 rollouts.
# Steps: synth (ALOHA JPEG and MCAP, as the inputs), ingest ALOHA, ingest MCAP, features,
# pair-swaps, train (built-in rvq), report, merge (the 200 episodes' plan in 2 shards) and
# rollout (the expert, 60 episodes at 64x64).
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 OLD_BINARY NEW_BINARY [ROUNDS] [WORKDIR]" >&2; exit 2; }
A=$(realpath "$1"); B=$(realpath "$2"); ROUNDS=${3:-3}; W=${4:-$(mktemp -d)}
mkdir -p "$W"
cd "$W"
if [ ! -d rec ]; then
  "$A" synth --out rec --episodes 1 --duration 10 --image-size 480x640 --seed 1 > /dev/null
  "$A" synth --out bags --episodes 1 --duration 10 --image-size 480x640 --format mcap --seed 1 > /dev/null
  "$A" synth --out big --episodes 20 --no-images --seed 3 > /dev/null
  "$A" ingest big --annotations big/annotations.csv --out bigds > /dev/null
  "$A" synth --out roll --episodes 5 --no-images --mode-scaler 0.2,0.5,0.8 --seed 2 > /dev/null
  "$A" ingest roll --annotations roll/annotations.csv --out rollouts > /dev/null
  for t in A B; do cp -r bigds "ds_$t"; done
  "$A" plan big --annotations big/annotations.csv --shards 2 --out plan.json > /dev/null
  for k in 0 1; do "$A" ingest --plan plan.json --shard $k/2 --out parts/part-$k > /dev/null; done
fi
steps=(synth synth-mcap ingest mcap features pairs train report merge rollout)
run_step() { # binary tag step
  local bin=$1 t=$2 s=$3 d="ds_$2"
  case $s in
    synth) "$bin" synth --out "syn_$t" --episodes 1 --duration 10 --image-size 480x640 --seed 1 --force ;;
    synth-mcap) "$bin" synth --out "synm_$t" --episodes 1 --duration 10 --image-size 480x640 --format mcap --seed 1 --force ;;
    merge) "$bin" merge plan.json parts --out "merged_$t" --force ;;
    rollout) "$bin" rollout --policy expert --episodes 10 --mode-scaler 0.1,0.9 --tasks look,pick,pour --image-size 64x64 --out "roll_$t" --force ;;
    ingest) "$bin" ingest rec --annotations rec/annotations.csv --out "img_$t" --image-size 128x128 --force ;;
    mcap) "$bin" ingest bags --out "mcap_$t" --image-size 128x128 --force ;;
    features) "$bin" features "$d" --force ;;
    pairs) "$bin" pair-swaps "$d" --force ;;
    train) "$bin" train "$d" --out "run_$t" --encode rollouts --force ;;
    report) "$bin" report rollouts --train "$d" --latents "run_$t/latents.parquet" --out "rep_$t" --force ;;
  esac
}
declare -A times
for r in $(seq 1 "$ROUNDS"); do
  order="A B"; [ $((r % 2)) -eq 0 ] && order="B A"
  for s in "${steps[@]}"; do
    for who in $order; do
      bin=$A; [ "$who" = B ] && bin=$B
      t0=$(date +%s.%N)
      run_step "$bin" "$who" "$s" > /dev/null 2>&1 || { echo "$who $s failed" >&2; exit 1; }
      t1=$(date +%s.%N)
      times[$who,$s]+="$(echo "$t1 - $t0" | bc) "
    done
  done
done
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
printf '| step | A s | B s | B/A |\n|---|---:|---:|---:|\n'
for s in "${steps[@]}"; do
  a=$(echo "${times[A,$s]}" | median); b=$(echo "${times[B,$s]}" | median)
  printf '| %s | %.2f | %.2f | %.2f |\n' "$s" "$a" "$b" "$(echo "$b / $a" | bc -l)"
done
