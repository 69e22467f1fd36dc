# Files one training call brought back (training.sh's $OUT/$MODE) into a results folder, as
# every GPU run since 2026-12-13 has kept them, then the steadier CPU evaluation of the run's policy:
#   bash experiments/gpu/collect.sh FILES_AT MODE RESULTS [RUNS]
# FILES_AT: the run tool's files_at (it holds MODE/); RESULTS: e.g.
# experiments/results/h100-2026-12-13-rse-seed2; RUNS (default /tmp/dexplore_runs): where run.tgz is
# unpacked, outside the repository (the policy is 13 MB). Writes
#   RESULTS/MODE/{metrics.jsonl.gz, scopes.pt.gz, summary.json, table1.md, train.csv, test.csv, train.log}
#   RESULTS/cpu_eval_repeatsN/MODE/{summary.json, table1.md, train.csv, test.csv, eval.log} (N = REPEATS)
# The evaluation is `dexplore-eval --repeats 4` on the CPU (2-4 minutes on 2 cores); REPEATS=0
# skips it. AS=NAME keeps the call under NAME instead of MODE in RESULTS and RUNS: a resumed run's
# call (training.sh RESUME=1) brings its files back under the same MODE as its first call, e.g.
#   AS=rse_it5_s1_840 bash experiments/gpu/collect.sh FILES_AT rse_it5_s1 RESULTS
# Stops at the first missing or unreadable input, naming it.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: collect.sh FILES_AT MODE RESULTS [RUNS]" >&2; exit 2; }
src=$1/$2; mode=${AS:-$2}; results=$3; runs=${4:-/tmp/dexplore_runs}; rep=${REPEATS:-4}
case $mode in */* | . | .. | "") echo "collect.sh: AS must be a plain folder name, got '$mode'" >&2; exit 2 ;; esac
kept=(metrics.jsonl scopes.pt summary.json table1.md train.csv test.csv train.log)
for f in "${kept[@]}" run.tgz; do
  [ -f "$src/$f" ] || { echo "collect.sh: $src/$f is missing (did the call end early?)" >&2; exit 1; }
done
dst=$results/$mode; mkdir -p "$dst"
for f in "${kept[@]}"; do cp "$src/$f" "$dst/"; done
chmod u+w "$dst"/*  # the run tool hands its files back read-only
gzip -9 -n -f "$dst/metrics.jsonl" "$dst/scopes.pt"
run=$runs/$mode; rm -rf "$run"; mkdir -p "$run"
tar xzf "$src/run.tgz" -C "$run" 2>/dev/null || { echo "collect.sh: $src/run.tgz is not a readable .tgz (the files above are kept in $dst)" >&2; exit 1; }
cp "$src/metrics.jsonl" "$run/"  # for dexplore-plot
echo "collect.sh: $dst written, run unpacked in $run"
if [ "$rep" -gt 0 ]; then
  ev=$results/cpu_eval_repeats$rep/$mode; mkdir -p "$ev"
  dexplore-eval "$run" --split train test --device cpu --repeats "$rep" --out "$run/eval_rep$rep" \
    2>&1 | tee "$ev/eval.log" | grep "dexplore-eval" || true
  [ -f "$run/eval_rep$rep/eval/summary.json" ] || { echo "collect.sh: dexplore-eval failed, see $ev/eval.log" >&2; exit 1; }
  cp "$run/eval_rep$rep/eval"/{summary.json,table1.md,train.csv,test.csv} "$ev/"
  echo "collect.sh: $ev written"
fi
