#!/usr/bin/env bash
# The feature cases on bunny-plane: phongrt's whole-frame render time with one feature added at a
# time, against its own diffuse frame, at each sample count; with a second binary, both side by side
# in one run (A B B A per round) and B/A per case. Mitsuba's side of the same table (diffuse,
# roughplastic for the specular case, the aov integrator for the layers case): benches/peers/run.sh
# --cases.
#
#   benches/peers/cases.sh [--runs N] [--spp "1 16"] [--threads T] [--size WxH] A_BINARY [B_BINARY]
#
# Cases (the specular ones on the bunny's material only, Ls = Ld as in Mitsuba's comparison):
#   diffuse      scenes/bench/bunny-plane.toml as it is
#   specular     Blinn, ks 0.5, shininess 50
#   layers       --aov depth,normal
#   spot         the light a spot aimed at the look-at point, cutoff 40°, exponent 4
#   fog          linear fog from 3 to 20
#   phong        Phong's (r·v)^α, ks 0.5, shininess 50
#   schlick      Blinn with ks(θ) = Schlick's W(θ), ks 0.5, shininess 50
#   four-lights  benches/peers/bunny-four-lights.toml (four point lights)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
runs=5 spps="1 16" threads=2 size=""
while [[ $# -gt 0 && $1 == --* ]]; do
  case $1 in
    --runs) runs=$2; shift 2 ;;
    --spp) spps=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    *) echo "cases.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[[ $# -ge 1 ]] || { echo "usage: cases.sh [--runs N] [--spp \"1 16\"] A_BINARY [B_BINARY]" >&2; exit 2; }
bins=("$@")
bunny=scenes/bench/bunny-plane.toml
spec=(--set 'material[0].specular=[0.5,0.5,0.5]' --set 'material[0].shininess=50'
  --set 'light[0].specular=[19.0986,19.0986,19.0986]')
declare -A args=(
  [diffuse]=""
  [specular]="${spec[*]}"
  [layers]="--aov depth,normal"
  [spot]="--set light[0].kind=\"spot\" --set light[0].direction=[3,-3.08,-1.5] --set light[0].spot_cutoff=40 --set light[0].spot_exponent=4"
  [fog]="--set fog.mode=\"linear\" --set fog.start=3 --set fog.end=20 --set fog.color=[0.5,0.55,0.6]"
  [phong]="${spec[*]} --set lighting.specular_model=\"phong\""
  [schlick]="${spec[*]} --set material[0].specular_weight=\"schlick\""
  [four-lights]=""
)
cases=(diffuse specular layers spot fog phong schlick four-lights)
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
# One render of case $2 at $3 spp by binary $1: its `render N s` time.
run() {
  local scene=$bunny extra=()
  [[ $2 == four-lights ]] && scene=benches/peers/bunny-four-lights.toml
  # shellcheck disable=SC2206
  [[ -n ${args[$2]} ]] && extra=(${args[$2]})
  [[ -n $size ]] && extra+=(--size "$size")
  "$1" render "$scene" -o "$dir/out.exr" --samples "$3" --threads "$threads" "${extra[@]}" 2>&1 |
    grep -o "render [0-9.]* s" | awk '{print $2}'
}
median() { sort -n | awk '{a[NR]=$1} END{print (a[int((NR+1)/2)]+a[int(NR/2)+1])/2}'; }
for spp in $spps; do
  for c in "${cases[@]}"; do
    for ((r = 0; r < runs; r++)); do
      if [[ ${#bins[@]} -eq 2 ]]; then
        echo "A $c $(run "${bins[0]}" "$c" "$spp")"; echo "B $c $(run "${bins[1]}" "$c" "$spp")"
        echo "B $c $(run "${bins[1]}" "$c" "$spp")"; echo "A $c $(run "${bins[0]}" "$c" "$spp")"
      else
        echo "A $c $(run "${bins[0]}" "$c" "$spp")"
      fi
    done
  done > "$dir/times"
  echo "spp $spp, $threads threads, medians of $runs$([[ ${#bins[@]} -eq 2 ]] && echo " (A and B each 2 per round, alternating)"):"
  med() { grep "^$1 $2 " "$dir/times" | awk '{print $3}' | median; }
  da=$(med A diffuse); [[ ${#bins[@]} -eq 2 ]] && db=$(med B diffuse)
  for c in "${cases[@]}"; do
    a=$(med A "$c")
    line=$(printf "  %-12s A %7.3f s  %5.2f× diffuse" "$c" "$a" "$(awk -v x="$a" -v d="$da" 'BEGIN{print x/d}')")
    if [[ ${#bins[@]} -eq 2 ]]; then
      b=$(med B "$c")
      line+=$(printf "   B %7.3f s  %5.2f× diffuse   B/A %.3f" "$b" \
        "$(awk -v x="$b" -v d="$db" 'BEGIN{print x/d}')" "$(awk -v a="$a" -v b="$b" 'BEGIN{print b/a}')")
    fi
    echo "$line"
  done
done
