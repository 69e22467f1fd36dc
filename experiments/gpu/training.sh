# One Inspire training run on the GPU for a fixed budget, then its evaluation (Table 1), as
# the README reports. Run twice, once with MODE=rse and once with MODE=norse (one run fits
# in a 10-minute device call):
#   source experiments/gpu/setup.sh && MODE=rse BUDGET=400 bash experiments/gpu/training.sh
# EXTRA holds further dexplore-train flags (e.g. EXTRA="--ppo.init-noise-std 0.5"). Only MODE=norse
# adds --no-rse by itself: another w/o-RSE label needs the flag in EXTRA. RESUME=1 (below) goes on
# with an earlier call's run of the same MODE for BUDGET more seconds.
out=${OUT:-out}; mode=${MODE:-rse}; budget=${BUDGET:-400}; hand=${HAND:-inspire}; runs=${RUNS:-/root/runs}
# every call starts on a bare interpreter: without setup.sh's PYTHONPATH nothing below can run
python3 -c "import tyro, warp, newton, mujoco_warp, dexplore_assets, dexplore_kernels" 2>/dev/null || {
  echo "training.sh: python3 cannot import dexplore's dependencies; begin every call with 'source experiments/gpu/setup.sh > /tmp/setup.log 2>&1;'" >&2; exit 2; }
mkdir -p "$out/$mode" "$runs"
flag=""; [ "$mode" = norse ] && flag="--no-rse"
# RESUME=1 continues $runs/$mode (an earlier call's run on the same warm machine) for
# BUDGET more seconds with its saved config; its curve's time axis goes on from where it stopped.
case "${RESUME:-0}" in 0|1) ;; *) echo "training.sh: RESUME must be 0 or 1, got '$RESUME'" >&2; exit 2 ;; esac
if [ "${RESUME:-0}" = 1 ]; then
  [ -z "$EXTRA" ] || { echo "training.sh: RESUME=1 continues the run with its saved config; EXTRA ('$EXTRA') would be ignored" >&2; exit 2; }
  [ -f "$runs/$mode/train_config.json" ] || { echo "training.sh: RESUME=1 but $runs/$mode holds no run (the machine went back?)" >&2; exit 2; }
  train=(--resume "$runs/$mode" --time-budget-s "$budget")
else
  train=(--preset gpu $flag --hand "$hand" --time-budget-s "$budget" --run-dir "$runs/$mode" --overwrite $EXTRA)
fi
timeout $((budget + 170)) python3 -m dexplore.cli.train "${train[@]}" 2>&1 | tee "$out/$mode/train.log" | tail -15
# a steadier evaluation figure: EVAL_REPEATS rollouts per sequence in one batch, all but the
# first with the palm start moved by up to 2 mm (dexplore-eval --repeats); its summary lines go
# to train.log (a call brings back at most 8 files). Off by default since 2026-12-13 (device
# time is scarce): run `dexplore-eval RUN --split train test --device cpu --repeats 4` on the
# unpacked run.tgz instead (about 4 minutes on 2 cores). EVAL_REPEATS=4 turns it on.
rep=${EVAL_REPEATS:-1}
[ "$rep" -gt 1 ] && python3 -m dexplore.cli.evaluate "$runs/$mode" --repeats "$rep" --out "$(dirname "$runs")/rep/$mode" 2>&1 |
  grep "dexplore-eval" | tee -a "$out/$mode/train.log"
python3 -c "import sys; from dexplore.cli.plot import export_scopes; export_scopes(sys.argv[1], sys.argv[2])" \
  "$runs/$mode" "$out/$mode/scopes.pt"
cp "$runs/$mode/metrics.jsonl" "$runs/$mode/eval/summary.json" "$runs/$mode/eval/table1.md" \
   "$runs/$mode"/eval/*.csv "$out/$mode/" 2>/dev/null
# run.tgz: a run folder dexplore-eval and dexplore-view read on any machine (the final policy
# alone, ~13 MB, since a call brings back files of at most 16 MiB; its config; provenance)
slim=${SLIM:-/root/slim}/$mode; rm -rf "$slim"; mkdir -p "$slim/checkpoints"
python3 -c "
import sys
from pathlib import Path
from dexplore.learn.policy_file import export_policy
from dexplore.learn.checkpoint import latest_checkpoint, write_latest
run, slim = Path(sys.argv[1]), Path(sys.argv[2])
export_policy(latest_checkpoint(run / 'checkpoints'), slim / 'checkpoints' / 'policy.pt')
write_latest(slim / 'checkpoints', 'policy.pt')" "$runs/$mode" "$slim" &&
  cp "$runs/$mode/train_config.json" "$runs/$mode/provenance.json" "$slim/" &&
  tar czf "$out/$mode/run.tgz" -C "$slim" .
ls -la "$out/$mode"  # 8 files: metrics.jsonl scopes.pt summary.json table1.md train.csv test.csv train.log run.tgz
