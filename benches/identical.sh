#!/usr/bin/env bash
# Byte-identity of two momo-data binaries' outputs, for refactors that must not change a byte:
# the same commands through OLD and NEW in the same directory (WORKDIR/run, moved to WORKDIR/A
# and WORKDIR/B after each, so that the files recording absolute paths — a run's manifest.json,
# a plan and its hash, the parts' partial.json — compare too), then every output file compared
# byte for byte. One file is left out: the pipeline's hash cache (.momo/hash-cache.json), which
# records each input's modification time.
#
#   benches/identical.sh OLD_BINARY NEW_BINARY [WORKDIR]
#
# Commands: `run` of pipelines/demo.toml and pipelines/expert.toml; MCAP synth ingested to
# Robomimic + LeRobot video and to LeRobot PNG at --jobs 1 and 2; ALOHA JPEG synth ingested at
# --jobs 1 and 2, `plan` into 2 shards, the shards, `merge` and `merge --adopt`; `validate`.
# Exit 0 when every compared file is identical, 1 otherwise (the differing files are printed).
set -Eeuo pipefail
[ $# -ge 2 ] || { echo "usage: $0 OLD_BINARY NEW_BINARY [WORKDIR]" >&2; exit 2; }
A=$(realpath "$1"); B=$(realpath "$2"); W=$(realpath -m "${3:-$(mktemp -d)}")
repo=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$W"
outputs() { # binary dir
  local bin=$1 d=$2
  rm -rf "$d" && mkdir -p "$d" && cd "$d"
  "$bin" run "$repo/pipelines/demo.toml" --workdir pipe
  "$bin" run "$repo/pipelines/expert.toml" --workdir pipe
  "$bin" synth --out bags --episodes 1 --duration 6 --image-size 96x128 --format mcap --seed 1
  "$bin" ingest bags --out mcap_video --image-size 64x64 --lerobot-images video
  "$bin" --jobs 1 ingest bags --out mcap_png1 --image-size 64x64 --formats lerobot
  "$bin" --jobs 2 ingest bags --out mcap_png2 --image-size 64x64 --formats lerobot
  "$bin" synth --out rec --episodes 1 --duration 6 --image-size 96x128 --seed 2
  "$bin" --jobs 1 ingest rec --annotations rec/annotations.csv --out aloha1 --image-size 64x64
  "$bin" --jobs 2 ingest rec --annotations rec/annotations.csv --out aloha2 --image-size 64x64
  "$bin" plan rec --annotations rec/annotations.csv --image-size 64x64 --shards 2 --out plan.json
  for k in 0 1; do
    "$bin" ingest --plan plan.json --shard $k/2 --out parts/part-$k
  done
  "$bin" merge plan.json parts --out merged
  cp -r parts parts_adopt
  "$bin" merge plan.json parts_adopt --out adopted --adopt
  "$bin" validate merged > validate.txt
  cd - > /dev/null
}
# (called plainly, not under `||`, so that `set -e` stops at the first failing command)
trap 'echo "a command failed: see $W/A.log or $W/B.log" >&2' ERR
echo "== OLD: $A" >&2
rm -rf "$W/A" "$W/B"
outputs "$A" "$W/run" > "$W/A.log" 2>&1
mv "$W/run" "$W/A"
echo "== NEW: $B" >&2
outputs "$B" "$W/run" > "$W/B.log" 2>&1
mv "$W/run" "$W/B"
trap - ERR
cd "$W/A"
same=0; differ=0; left_out=0
while IFS= read -r f; do
  if [[ $f == */.momo/hash-cache.json ]]; then
    left_out=$((left_out + 1))
  elif cmp -s "$f" "$W/B/$f"; then
    same=$((same + 1))
  else
    differ=$((differ + 1)); echo "differs: $f"
  fi
done < <(find . -type f | sort)
only_b=$(cd "$W/B" && find . -type f | sort | while IFS= read -r f; do [ -e "$W/A/$f" ] || echo "$f"; done)
[ -z "$only_b" ] || { echo "only in NEW:"; echo "$only_b"; differ=$((differ + 1)); }
echo "identical: $same, differing: $differ, left out (hash caches): $left_out"
[ "$differ" -eq 0 ]
