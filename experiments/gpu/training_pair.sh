# The RSE ablation in one device call: MODE=rse and MODE=norse training.sh runs launched side
# by side on the same GPU (each with its own 4096 worlds, so each gets a share of the card:
# a side-by-side comparison under identical conditions, but not a solo-card time budget).
#   source experiments/gpu/setup.sh && BUDGET=380 bash experiments/gpu/training_pair.sh
out=${OUT:-out}; mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
MODE=rse bash experiments/gpu/training.sh > "$out/rse.txt" 2>&1 &
p1=$!
MODE=norse bash experiments/gpu/training.sh > "$out/norse.txt" 2>&1 &
p2=$!
( while sleep 60; do nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader; done ) > "$out/gpu_util.txt" 2>&1 &
mon=$!
wait $p1 $p2
kill $mon 2>/dev/null
tail -n 6 "$out/rse.txt" "$out/norse.txt"
# a device call returns at most 8 files of at most 16 MiB: pack both runs into one archive,
# beside each run's policy archive (~13 MB each)
for m in rse norse; do [ -f "$out/$m/run.tgz" ] && mv "$out/$m/run.tgz" "$out/${m}_run.tgz"; done
tar czf "$out/pair.tgz" -C "$out" rse norse rse.txt norse.txt gpu_util.txt && \
  (cd "$out" && rm -rf rse norse rse.txt norse.txt gpu_util.txt)
ls -la "$out"
