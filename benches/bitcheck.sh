#!/bin/bash
# Bit-identity of two phongrt binaries: every bundled scene (scenes/, scenes/lecture/, scenes/bench/)
# rendered at its own size with every layer, under each ray kernel this CPU has, and `explain --json`
# at three pixels per scene; EXR bytes and JSON compared. Prints one line per difference and
# "same (N)" or "DIFFERENT (k of N)"; exit 1 when anything differs.
# Usage: benches/bitcheck.sh OLD_BINARY NEW_BINARY [KERNELS...]   (default: portable sse2 avx2 avx512)
set -uo pipefail
A=$1; B=$2; shift 2
kernels=("$@"); [ ${#kernels[@]} -gt 0 ] || kernels=(portable sse2 avx2 avx512)
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
n=0; bad=0
layers() { # every layer of a scene with $1 lights
  local l="emission,ambient,diffuse,specular,fog,normal,depth,position"
  for ((i = 0; i < $1; i++)); do l="$l,light$i,light$i.shadow,light$i.visibility,light$i.occluder"; done
  echo "$l"
}
for s in scenes/*.toml scenes/lecture/*.toml scenes/bench/*.toml; do
  nl=$("$A" explain "$s" --pixel 0,0 --json --size 8x8 2>/dev/null | grep -o '"light":' | wc -l)
  [ "$nl" -gt 0 ] || nl=$(grep -c '^\[\[lights\]\]' "$s")
  for k in "${kernels[@]}"; do
    PHONGRT_KERNEL=$k "$A" render "$s" -o "$dir/a.exr" --aov "$(layers "$nl")" --threads 2 >/dev/null 2>&1 || { echo "skip $s $k (old binary failed)"; continue; }
    PHONGRT_KERNEL=$k "$B" render "$s" -o "$dir/b.exr" --aov "$(layers "$nl")" --threads 2 >/dev/null 2>&1
    n=$((n + 1))
    cmp -s "$dir/a.exr" "$dir/b.exr" || { echo "differs: $s ($k)"; bad=$((bad + 1)); }
  done
  for p in 3,3 100,80 200,150; do
    "$A" explain "$s" --pixel $p --json > "$dir/a.json" 2>&1
    "$B" explain "$s" --pixel $p --json > "$dir/b.json" 2>&1
    n=$((n + 1))
    cmp -s "$dir/a.json" "$dir/b.json" || { echo "differs: explain $s $p"; bad=$((bad + 1)); }
  done
done
if [ $bad = 0 ]; then echo "same ($n)"; else echo "DIFFERENT ($bad of $n)"; exit 1; fi
