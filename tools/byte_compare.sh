#!/usr/bin/env bash
# Byte-compare what two momo-data binaries write for the same inputs: the demo pipeline and an
# ingest of each committed sample. For refactors that must not change any output.
#
#   tools/byte_compare.sh OLD_BINARY NEW_BINARY
#
# Build the old binary from a worktree first, e.g.
#   git worktree add /tmp/old HEAD~3 && (cd /tmp/old && cargo build --release)
# Prints every differing file and exits 1 if any differs besides the two that hold mtimes or
# absolute paths by design (.momo/hash-cache.json, demo/run/manifest.json).
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: $0 OLD_BINARY NEW_BINARY" >&2; exit 2; }
repo="$(cd "$(dirname "$0")/.." && pwd)"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
i=0
for bin in "$1" "$2"; do
  out="$work/$i"
  mkdir -p "$out"
  (cd "$repo" && "$bin" run pipelines/demo.toml --workdir "$out" > /dev/null 2> "$work/log") \
    || { cat "$work/log" >&2; exit 2; }
  for s in "$repo"/samples/*/; do
    name=$(basename "$s")
    "$bin" ingest "$s" --annotations "$s/annotations.csv" --out "$out/sample_$name" \
      > /dev/null 2> "$work/log" || { cat "$work/log" >&2; exit 2; }
  done
  i=$((i + 1))
done
differ=0
while IFS= read -r f; do
  case "$f" in ./.momo/hash-cache.json|./demo/run/manifest.json) continue ;; esac
  if ! cmp -s "$work/0/$f" "$work/1/$f"; then echo "differs: $f"; differ=1; fi
done < <(cd "$work/0" && find . -type f | sort)
n0=$(cd "$work/0" && find . -type f | wc -l); n1=$(cd "$work/1" && find . -type f | wc -l)
if [ "$n0" != "$n1" ]; then echo "file counts differ: $n0 vs $n1"; differ=1; fi
echo "$n0 files compared"
exit $differ
