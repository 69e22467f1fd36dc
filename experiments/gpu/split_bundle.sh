#!/usr/bin/env bash
# Re-split the GPU bundle of shared/device/make-bundle (.gpu1/part1 + .gpu2/part2, ~50 MB each)
# into three parts of ~33 MB: .gpu1/part1, .gpu2/part2, .gpu3/part3 (all git-ignored).
#
# Why: a device call carries at most 64 MiB, the tracked tree included. With 50-MB halves only
# ~12 MiB were left for the tracked files (11.4 MiB on 2026-12-12, growing with every results
# folder); with thirds ~29 MiB are. It costs one more short call (a copy, a few seconds):
#   call 1 (carry .gpu1):  mkdir -p /root/b && cp .gpu1/part1 .gpu1/warpcache.tar.xz /root/b/
#   call 2 (carry .gpu2):  cp .gpu2/part2 /root/b/
#   call 3 (carry .gpu3 .whl):  source experiments/gpu/setup.sh
# setup.sh unpacks three parts when .gpu3/part3 travelled, the two halves otherwise.
#
# Usage (from the project root, once after make-bundle):  bash experiments/gpu/split_bundle.sh
# The warp kernel cache (.gpu1/warpcache.tar.xz) is kept where it is.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
for d in /.gpu1/ /.gpu2/ /.gpu3/; do grep -qxF "$d" .git/info/exclude || echo "$d" >> .git/info/exclude; done
if [ -s .gpu3/part3 ]; then echo "already in three parts: $(ls -l .gpu1/part1 .gpu2/part2 .gpu3/part3 | awk '{print $5}' | xargs)"; exit 0; fi
[ -s .gpu1/part1 ] && [ -s .gpu2/part2 ] || { echo "split_bundle: run ../shared/device/make-bundle first (no .gpu1/part1 + .gpu2/part2)" >&2; exit 1; }
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
cat .gpu1/part1 .gpu2/part2 > "$work/bundle.tar.xz"
xz -t "$work/bundle.tar.xz"   # the halves must make one intact stream before anything is replaced
sum=$(sha256sum < "$work/bundle.tar.xz")
size=$(stat -c %s "$work/bundle.tar.xz"); third=$(( (size + 2) / 3 ))
mkdir -p .gpu3
split -b "$third" -d -a 1 "$work/bundle.tar.xz" "$work/p"
[ "$(cat "$work/p0" "$work/p1" "$work/p2" | sha256sum)" = "$sum" ] || { echo "split_bundle: re-split does not match" >&2; exit 1; }
mv "$work/p0" .gpu1/part1; mv "$work/p1" .gpu2/part2; mv "$work/p2" .gpu3/part3
echo "bundle: $(( size / 1048576 )) MiB in three parts: $(stat -c %s .gpu1/part1 .gpu2/part2 .gpu3/part3 | xargs) bytes"
