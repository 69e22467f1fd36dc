# Source on a bare GPU machine whose image has PyTorch but not Warp/Newton (the lent
# machine of shared/device/README.md): unpacks the two- or three-part bundle once, installs carried
# wheels, unpacks the prebuilt sm_90 Warp kernel cache (experiments/gpu/prebuild_cache.py)
# when call 1 brought one, and puts dexplore, dexplore_kernels and dexplore_assets on
# PYTHONPATH.
#   source experiments/gpu/setup.sh
set -e
if [ ! -d /root/site/warp ]; then
  mkdir -p /root/site
  if [ -f .gpu3/part3 ]; then  # three parts (experiments/gpu/split_bundle.sh): calls 1 and 2 left part1, part2
    [ -f /root/b/part1 ] && [ -f /root/b/part2 ] || { echo "setup: /root/b lacks part1 or part2: this machine missed call 1 or 2, start again from call 1" >&2; return 1; }
    cat /root/b/part1 /root/b/part2 .gpu3/part3 | xz -d | tar -x -C /root/site
  else
    cat /root/b/part1 .gpu2/part2 | xz -d | tar -x -C /root/site
  fi
fi
if [ -d .whl ] && ls .whl/*.whl >/dev/null 2>&1; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /root/site .whl/*.whl 2>/dev/null || true
fi
mkdir -p /root/shim /root/warpcache
if [ -f /root/b/warpcache.tar.xz ] && [ ! -f /root/warpcache/.unpacked ]; then
  tar -xJf /root/b/warpcache.tar.xz -C /root/warpcache && touch /root/warpcache/.unpacked
fi
# The prebuilt cache holds cubins; make Warp look for cubins (its automatic choice may be PTX).
cat > /root/shim/sitecustomize.py <<'PY'
import os
if os.environ.get("DEXPLORE_WARP_CUBIN"):
    import warp
    warp.config.cuda_output = "cubin"
PY
ln -sfn "$PWD/kernels" /root/shim/dexplore_kernels
ln -sfn "$PWD/assets" /root/shim/dexplore_assets
export PYTHONPATH=/root/site:/root/shim:$PWD PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/root/warpcache DEXPLORE_WARP_CUBIN=1
echo "setup: warp cache $(ls /root/warpcache/*/ 2>/dev/null | wc -l) modules"
set +e
