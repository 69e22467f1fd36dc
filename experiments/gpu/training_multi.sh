# Several training.sh runs side by side on one GPU, each with its own 4096 worlds and run
# folder, for an A/B/C under identical conditions in one device call (each run gets a share
# of the card, so this compares recipes; it is not a solo-card time budget).
# RUNS: ';'-separated entries "LABEL [dexplore-train flags...]" (LABEL norse adds --no-rse).
#   source experiments/gpu/setup.sh && BUDGET=360 \
#     RUNS="base;noshape --sim.shape-scale 1 1;kl --ppo.desired-kl 0.02" bash experiments/gpu/training_multi.sh
# ARCHIVE names the returned archive (default multi: $OUT/multi.tgz); training_pair.sh is this
# with RUNS="rse;norse" ARCHIVE=pair.
out=${OUT:-out}; archive=${ARCHIVE:-multi}; mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
IFS=';' read -ra specs <<< "${RUNS:?set RUNS}"
labels=(); pids=()
for s in "${specs[@]}"; do
  s=$(echo "$s" | sed 's/^ *//; s/ *$//'); label=${s%% *}; flags=""; [ "$s" != "$label" ] && flags=${s#* }
  labels+=("$label")
  MODE=$label EXTRA="$flags" bash experiments/gpu/training.sh > "$out/$label.txt" 2>&1 &
  pids+=($!)
done
( while sleep 60; do nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader; done ) > "$out/gpu_util.txt" 2>&1 &
mon=$!
wait "${pids[@]}"
kill $mon 2>/dev/null
for l in "${labels[@]}"; do echo "== $l"; tail -n 4 "$out/$l.txt"; cat "$out/$l/table1.md" 2>/dev/null | head -8; done
# a device call returns at most 8 files of at most 16 MiB: pack the runs into one archive,
# beside each run's policy archive (~13 MB each; so at most 6 runs)
for l in "${labels[@]}"; do [ -f "$out/$l/run.tgz" ] && mv "$out/$l/run.tgz" "$out/${l}_run.tgz"; done
(cd "$out" && tar czf "$archive.tgz" "${labels[@]}" $(printf '%s.txt ' "${labels[@]}") gpu_util.txt && \
  rm -rf "${labels[@]}" $(printf '%s.txt ' "${labels[@]}") gpu_util.txt)
ls -la "$out"
