#!/usr/bin/env bash
# Render the shipped example shot: a procedural scene with exact depth, defocused by a 50 mm f/1.4 lens
# focused at 3 m. Sets up the project's virtual environment on first use. Output: renders/example/.
set -euo pipefail
cd "$(dirname "$0")"
tools/venv.sh
.venv/bin/python example_shots/make_example.py example_shots/still
mkdir -p renders/example
.venv/bin/rays-vfx info example_shots/still/scene.exr
.venv/bin/rays-vfx render example_shots/still/scene.exr -o renders/example/scene_50mm_f1.4_3m.exr \
  --focal-length-mm 50 --fstop 1.4 --focus-distance-m 3 --sensor-width-mm 36
# The same frame as a patient sees it: keratoconus, 5 mm pupil, accommodated to the figure at 3 m.
.venv/bin/rays-vfx render example_shots/still/scene.exr -o renders/example/scene_keratoconus_5mm.exr \
  --eye keratoconus --pupil-mm 5 --fov-deg 39.6 --focus-distance-m 3
# That eye's DPSF bank, with its contact sheet and wavefront/MTF plot beside it.
.venv/bin/rays-vfx dpsf --eye keratoconus --pupil-mm 5 --fov-deg 39.6 --width-px 960 --focus-distance-m 3 \
  -o renders/example/keratoconus_bank.exr
