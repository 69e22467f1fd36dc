# The RSE ablation in one device call: MODE=rse and MODE=norse training.sh runs launched side
# by side on the same GPU (each with its own 4096 worlds, so each gets a share of the card:
# a side-by-side comparison under identical conditions, but not a solo-card time budget).
# Returns $OUT/pair.tgz (both runs) beside rse_run.tgz and norse_run.tgz (their policies).
#   source experiments/gpu/setup.sh && BUDGET=380 bash experiments/gpu/training_pair.sh
RUNS="rse;norse" ARCHIVE=pair exec bash experiments/gpu/training_multi.sh
