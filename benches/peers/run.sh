#!/usr/bin/env bash
# Side by side with Mitsuba 3 (llvm_ad_rgb): bunny-plane and dragon-plane at 1 and 16 spp, 2 threads,
# medians of alternating runs. Mitsuba's LLVM back end needs a libLLVM: Debian's libllvm19
# (`apt-get install libllvm19`, as root; with drjit 1.5, libllvm16 aborts in instruction selection
# on `fminimum`) or DRJIT_LIBLLVM_PATH. Makes a Python venv with mitsuba and numpy under
# target/peers-venv (PEERS_VENV to use another).
#
#   benches/peers/run.sh [--runs N] [--spp 1 16] [--cases diffuse specular layers] [scene.toml ...]
#
# (--cases: see compare.py; phongrt's own feature table, against its diffuse frame:
# benches/peers/cases.sh.)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
venv=${PEERS_VENV:-$root/target/peers-venv}
if [[ ! -x $venv/bin/python ]]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet mitsuba numpy
fi
if [[ -z ${DRJIT_LIBLLVM_PATH:-} ]]; then
  for p in /usr/lib/{x86_64,aarch64}-linux-gnu/libLLVM.so.19.1 /usr/lib/{x86_64,aarch64}-linux-gnu/libLLVM-16.so.1; do
    [[ -e $p ]] && export DRJIT_LIBLLVM_PATH=$p && break
  done
fi
[[ -n ${DRJIT_LIBLLVM_PATH:-} ]] || { echo "run.sh: libLLVM not found: apt-get install libllvm19, or set DRJIT_LIBLLVM_PATH" >&2; exit 2; }
cargo build --release --quiet
scenes=()
args=()
for a in "$@"; do
  if [[ $a == *.toml ]]; then scenes+=("$a"); else args+=("$a"); fi
done
[[ ${#scenes[@]} -gt 0 ]] || scenes=(scenes/bench/bunny-plane.toml scenes/bench/dragon-plane.toml)
exec "$venv/bin/python" benches/peers/compare.py --phongrt "$root/target/release/phongrt" "${scenes[@]}" "${args[@]}"
