# The GPU benchmarks of the README, in one call (each step time-limited so the rest still runs):
#   source experiments/gpu/setup.sh && bash experiments/gpu/benchmarks.sh
# BENCH picks the steps (default "kernels train sim"); T_* limit each; SIM_WORLDS, SIM_HANDS,
# SIM_STEPS narrow the world benchmark.
out=${OUT:-out}; mkdir -p "$out"; bench=${BENCH:-kernels train sim}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python3 -c "import warp as wp, newton, torch; wp.init(); print('warp', wp.__version__, 'newton', newton.__version__, 'torch', torch.__version__, wp.get_cuda_devices(), wp.config.cuda_output)"
n0=$(ls /root/warpcache/*/ 2>/dev/null | wc -l)
for b in $bench; do
  t0=$(date +%s)
  case $b in
    kernels) timeout ${T_KERNELS:-150} python3 experiments/bench_kernels.py --device cuda:0 --worlds 4096 16384 \
               --out "$out/bench_kernels.json" 2>&1 | tee "$out/bench_kernels.log" | tail -30 ;;
    train) timeout ${T_TRAIN:-200} python3 experiments/bench_train.py --device cuda:0 --worlds ${TRAIN_WORLDS:-4096} \
               --out "$out/bench_train.json" 2>&1 | tee "$out/bench_train.log" | tail -8 ;;
    sim) timeout ${T_SIM:-200} python3 experiments/bench_sim.py --device cuda:0 --worlds ${SIM_WORLDS:-1024 4096 16384} \
               --substeps 2 4 8 --hands ${SIM_HANDS:-inspire allegro} ${SIM_STEPS:+--steps $SIM_STEPS} \
               --out "$out/bench_sim_${SIM_HANDS:-all}.json" 2>&1 | tee "$out/bench_sim_${SIM_HANDS:-all}.log" | tail -30 ;;
  esac
  echo "[$b: $(( $(date +%s) - t0 )) s; warp modules compiled here so far: $(( $(ls /root/warpcache/*/ 2>/dev/null | wc -l) - n0 ))]"
done
