# Source on a bare GPU machine whose image has PyTorch but not Warp/Newton (the lent
# machine of shared/device/README.md): unpacks the two-part bundle once, installs carried
# wheels, and puts dexplore, dexplore_kernels and dexplore_assets on PYTHONPATH.
#   source experiments/gpu/setup.sh
set -e
if [ ! -d /root/site/warp ]; then
  mkdir -p /root/site
  cat /root/b/part1 .gpu2/part2 | xz -d | tar -x -C /root/site
fi
if [ -d .whl ] && ls .whl/*.whl >/dev/null 2>&1; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /root/site .whl/*.whl 2>/dev/null || true
fi
mkdir -p /root/shim
ln -sfn "$PWD/kernels" /root/shim/dexplore_kernels
ln -sfn "$PWD/assets" /root/shim/dexplore_assets
export PYTHONPATH=/root/site:/root/shim:$PWD PYTHONUNBUFFERED=1
set +e
