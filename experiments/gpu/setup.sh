# Source on a bare GPU machine whose image has PyTorch but not Warp/Newton (the lent
# machine of shared/device/README.md): unpacks the two- or three-part bundle once, installs carried
# wheels, unpacks the prebuilt sm_90 Warp kernel cache (experiments/gpu/prebuild_cache.py)
# when call 1 brought one, and puts dexplore, dexplore_kernels and dexplore_assets on
# PYTHONPATH.
#   source experiments/gpu/setup.sh > /tmp/setup.log 2>&1; tail -3 /tmp/setup.log
# A missing part or a broken bundle makes `source` return 1 with a line saying what to do; it
# does not end the caller's shell (so that line still reaches `tail`), and a half-unpacked
# bundle is removed, so the next call unpacks it again. SETUP_ROOT (default /root) is where the
# parts are looked for (SETUP_ROOT/b) and everything is unpacked (for the CPU test).
_dexplore_setup() {
  local - root=${SETUP_ROOT:-/root}
  set -o pipefail
  if [ ! -d "$root/site/warp" ]; then
    mkdir -p "$root/site" || return 1
    if [ -f .gpu3/part3 ]; then  # three parts (experiments/gpu/split_bundle.sh): calls 1 and 2 left part1, part2
      if [ ! -f "$root/b/part1" ] || [ ! -f "$root/b/part2" ]; then
        echo "setup: $root/b lacks part1 or part2: this machine missed call 1 or 2 (a fresh machine after a take-back?), start again from call 1" >&2
        return 1
      fi
      cat "$root/b/part1" "$root/b/part2" .gpu3/part3 | xz -d | tar -x -C "$root/site"
    else
      [ -f "$root/b/part1" ] || { echo "setup: $root/b/part1 is missing: start again from call 1" >&2; return 1; }
      cat "$root/b/part1" .gpu2/part2 | xz -d | tar -x -C "$root/site"
    fi
    if [ $? -ne 0 ] || [ ! -d "$root/site/warp" ]; then
      rm -rf "$root/site"
      echo "setup: the bundle did not unpack into $root/site/warp (a part from another bundle, or cut short?); removed it, start again from call 1" >&2
      return 1
    fi
  fi
  if [ -d .whl ] && ls .whl/*.whl >/dev/null 2>&1; then
    python3 -m pip install -q --no-index --no-deps --no-compile --target "$root/site" .whl/*.whl 2>/dev/null || true
  fi
  mkdir -p "$root/shim" "$root/warpcache" || return 1
  if [ -f "$root/b/warpcache.tar.xz" ] && [ ! -f "$root/warpcache/.unpacked" ]; then
    tar -xJf "$root/b/warpcache.tar.xz" -C "$root/warpcache" && touch "$root/warpcache/.unpacked"
  fi
  # The prebuilt cache holds cubins; make Warp look for cubins (its automatic choice may be PTX).
  cat > "$root/shim/sitecustomize.py" <<'PY'
import os
if os.environ.get("DEXPLORE_WARP_CUBIN"):
    import warp
    warp.config.cuda_output = "cubin"
PY
  ln -sfn "$PWD/kernels" "$root/shim/dexplore_kernels"
  ln -sfn "$PWD/assets" "$root/shim/dexplore_assets"
  export PYTHONPATH="$root/site:$root/shim:$PWD" PYTHONUNBUFFERED=1 WARP_CACHE_PATH="$root/warpcache" DEXPLORE_WARP_CUBIN=1
  echo "setup: warp cache $(ls "$root"/warpcache/*/ 2>/dev/null | wc -l) modules"
}
_dexplore_setup
_dexplore_setup_rc=$?
unset -f _dexplore_setup
return $_dexplore_setup_rc 2>/dev/null || exit $_dexplore_setup_rc
