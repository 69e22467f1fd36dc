# One Inspire training run on the GPU for a fixed budget, then its evaluation (Table 1), as
# the README reports. Run twice, once with MODE=rse and once with MODE=norse (one run fits
# in a 10-minute device call):
#   source experiments/gpu/setup.sh && MODE=rse BUDGET=400 bash experiments/gpu/training.sh
# EXTRA holds further dexplore-train flags (e.g. EXTRA="--ppo.init-noise-std 0.5").
out=${OUT:-out}; mode=${MODE:-rse}; budget=${BUDGET:-400}; hand=${HAND:-inspire}
mkdir -p "$out/$mode" /root/runs
flag=""; [ "$mode" = norse ] && flag="--no-rse"
timeout $((budget + 170)) python3 -m dexplore.cli.train --preset gpu $flag --hand "$hand" \
  --time-budget-s "$budget" --run-dir "/root/runs/$mode" --overwrite $EXTRA 2>&1 | tee "$out/$mode/train.log" | tail -15
python3 -c "from dexplore.cli.plot import export_scopes; export_scopes('/root/runs/$mode', '$out/$mode/scopes.pt')"
cp /root/runs/$mode/metrics.jsonl /root/runs/$mode/eval/summary.json /root/runs/$mode/eval/table1.md \
   /root/runs/$mode/eval/*.csv /root/runs/$mode/provenance.json "$out/$mode/" 2>/dev/null
ls -la "$out/$mode"
