#!/usr/bin/env bash
# Rays-only rates, Embree 3 (Debian's libembree-dev) beside phongrt's kernel, in one run: the 1 spp
# primary rays of bunny-plane and dragon-plane (1920 x 1080, pixel centres) and one shadow ray per
# hit toward the point light, on one thread (Mrays/s per thread). Embree: one ray per call and
# 16-wide packets (benches/peers/embree_rays.c); phongrt: examples/ray_rates.rs (8 x 8 tiles, packets
# of 64, shadow rays only where the surface faces the light).
#
#   benches/peers/embree.sh [runs]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
runs=${1:-5}
[[ -e /usr/include/embree3/rtcore.h ]] || { echo "embree.sh: apt-get install libembree-dev" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cc -O2 -o "$tmp/embree_rays" benches/peers/embree_rays.c -lembree3 -lm
cargo build --release --quiet --example ray_rates
# The values of scenes/bench/*-plane.toml: model, scale, translation; camera; light.
cam="0 1 3.2  0 0.42 0  30  -3 3.5 1.5  1920 1080"
gunzip -c scenes/bench/models/stanford-bunny.obj.gz > "$tmp/bunny.obj"
gunzip -c scenes/bench/models/stanford-dragon.obj.gz > "$tmp/dragon.obj"
for scene in "bunny 6.48 0.1091 -0.21375 0.0100" "dragon 6.92 0.0407 -0.36488 0.0320"; do
  set -- $scene
  echo "== $1-plane"
  "$tmp/embree_rays" "$tmp/$1.obj" $2 $3 $4 $5 $cam "$runs"
  RAYON_NUM_THREADS=1 target/release/examples/ray_rates "scenes/bench/$1-plane.toml" "$runs"
done
