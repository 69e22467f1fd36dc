#!/usr/bin/env bash
# What each bundle call would carry to the device machine, against its 64-MiB limit: the tracked
# and untracked-not-ignored files (they travel with every call) plus that call's carried paths.
#   bash experiments/gpu/sizes.sh
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
tree=$( { git ls-files -z; git ls-files -z --others --exclude-standard; } | xargs -0 stat -c %s 2>/dev/null | awk '{s+=$1} END {print s+0}')
mib() { awk -v b="$1" 'BEGIN {printf "%.1f", b / 1048576}'; }
size() { local s=0 p; for p in "$@"; do [ -e "$p" ] && s=$((s + $(du -sb "$p" | cut -f1))); done; echo "$s"; }
echo "working tree (travels with every call): $(mib "$tree") MiB"
if [ -s .gpu3/part3 ]; then calls=(".gpu1" ".gpu2" ".gpu3 .whl"); else calls=(".gpu1" ".gpu2 .whl"); fi
for d in .ckpt*/; do [ -d "$d" ] && calls+=("${d%/}"); done  # a run staged by pack_run.py, one call per folder
[ -d .corpus ] && calls+=(".corpus")  # the large corpus for bench_corpus_scale.py (experiments/gpu/README.md)
worst=0
for i in "${!calls[@]}"; do
  # shellcheck disable=SC2086
  c=$(size ${calls[$i]}); total=$((tree + c)); [ "$total" -gt "$worst" ] && worst=$total
  printf 'call %d (carry %s): %s MiB\n' "$((i + 1))" "${calls[$i]}" "$(mib "$total")"
done
limit=$((64 * 1048576))
if [ "$worst" -gt "$limit" ]; then echo "over the 64-MiB limit: bash experiments/gpu/split_bundle.sh, or carry less" >&2; exit 1; fi
echo "every call fits (largest $(mib "$worst") of 64 MiB)"
