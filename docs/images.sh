#!/bin/sh
# Regenerates every picture in docs/ from the bundled scenes, with phongrt's own commands.
#
#   docs/images.sh            # writes docs/*.png (run from the repository root; phongrt on PATH,
#                             # e.g. after `cargo install --path .`)
#   docs/images.sh OUT small  # the same pictures at a quarter of the size into OUT (what the test
#                             # suite runs, tests/docs.rs, to keep this script working)
set -eu
out=${1:-docs}
small=${2:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"

# --size for the small run: a quarter of each scene's width and height.
size() { if [ -n "$small" ]; then echo "--size $1"; fi; }

# The lecture deck (docs/lecture.md) and its contact sheet: the README's first picture.
phongrt batch scenes/lecture/deck.txt -o "$work/deck" $(size 80x60) > /dev/null 2>&1
phongrt sheet "$work/deck" -o "$out/lecture_sheet.png" --columns 5 \
    --diff 22_shading_phong,21_shading_gouraud

# Shading methods, shadows and fog (docs/shading.md).
phongrt batch scenes/shading_flat.toml scenes/shading_gouraud.toml scenes/shading_phong.toml \
    scenes/highlight_gouraud.toml scenes/highlight_phong.toml scenes/shadows_cast_self.toml \
    scenes/fog_linear.toml scenes/fog_exp.toml scenes/fog_exp2.toml -o "$work/gallery" \
    $(size 160x100) > /dev/null 2>&1
phongrt render scenes/shadows_cast_self.toml --illustrate shadows \
    -o "$work/gallery/shadows_cast_self_illustrated.exr" $(size 160x100) 2> /dev/null
phongrt sheet "$work/gallery" -o "$out/shading_gallery.png" --columns 4 \
    --diff shading_phong,shading_gouraud --diff highlight_phong,highlight_gouraud

# Blinn minus Phong specular (docs/diff-and-report.md).
phongrt render scenes/ambient_diffuse_specular.toml -o "$work/blinn.exr" $(size 160x120) 2> /dev/null
phongrt render scenes/phong_specular.toml -o "$work/phong.exr" $(size 160x120) 2> /dev/null
phongrt diff "$work/blinn.exr" "$work/phong.exr" --png "$out/diff_blinn_phong.png" > /dev/null

# Speed against error (docs/diff-and-report.md).
phongrt report scenes/shading_phong.toml -o "$work/report" $(size 160x90) > /dev/null 2>&1
cp "$work/report/report.png" "$out/report_shading_phong.png"

# One pixel explained (docs/explain.md): a floor point lit by Phong's mirrored r.
if [ -n "$small" ]; then pixel=62,97; else pixel=250,390; fi
phongrt explain scenes/phong_specular.toml --pixel "$pixel" $(size 160x120) \
    --figure "$out/explain_figure.png" > /dev/null
