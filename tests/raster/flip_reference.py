#!/usr/bin/env python3
"""NVIDIA's FLIP (the flip-evaluator package) on two raw float32 RGB images, for tests/compare.rs.

    flip_reference.py REF.f32 TEST.f32 WIDTH HEIGHT OUT_PREFIX

REF and TEST hold linear RGB, row-major from the top-left pixel. Prints one JSON object with the mean
LDR-FLIP (of the images clamped to [0, 1], as linear RGB) and HDR-FLIP and HDR-FLIP's exposures, and
writes the two error maps as OUT_PREFIX.ldr.f32 and OUT_PREFIX.hdr.f32.
"""
import json
import sys

import flip_evaluator as flip
import numpy as np

ref_path, test_path, w, h, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
ref = np.fromfile(ref_path, dtype="<f4").reshape(h, w, 3)
test = np.fromfile(test_path, dtype="<f4").reshape(h, w, 3)
ldr_map, ldr_mean, _ = flip.evaluate(ref.clip(0, 1), test.clip(0, 1), "LDR", inputsRGB=False, applyMagma=False)
hdr_map, hdr_mean, p = flip.evaluate(ref, test, "HDR", applyMagma=False)
np.asarray(ldr_map, dtype="<f4").tofile(out + ".ldr.f32")
np.asarray(hdr_map, dtype="<f4").tofile(out + ".hdr.f32")
print(json.dumps({"ldr": float(ldr_mean), "hdr": float(hdr_mean), "start": p["startExposure"],
                  "stop": p["stopExposure"], "count": p["numExposures"]}))
