#!/bin/bash
# Side-by-side render times of two phongrt binaries: A B B A, N rounds, 2 threads; prints the sorted
# times, the medians and B/A. Usage: benches/ab_render.sh A_BINARY B_BINARY [N] [SCENE]
set -euo pipefail
A=$1; B=$2; N=${3:-5}; S=${4:-scenes/bench/bunny-plane.toml}
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
run() { "$1" render "$S" -o "$dir/$2.exr" --threads 2 2>&1 | grep -o "render [0-9.]* s" | awk '{print $2}'; }
for _ in $(seq "$N"); do
  echo "A $(run "$A" A)"; echo "B $(run "$B" B)"; echo "B $(run "$B" B)"; echo "A $(run "$A" A)"
done > "$dir/times"
med() { grep "^$1" "$dir/times" | awk '{print $2}' | sort -n | awk '{a[NR]=$1} END{print (a[int((NR+1)/2)]+a[int(NR/2)+1])/2}'; }
for w in A B; do echo "$w: $(grep "^$w" "$dir/times" | awk '{print $2}' | sort -n | tr '\n' ' ')"; done
ma=$(med A); mb=$(med B)
echo "median A $ma s, B $mb s, B/A $(awk -v a="$ma" -v b="$mb" 'BEGIN{printf "%.3f", b/a}')"
