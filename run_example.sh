#!/usr/bin/env bash
# Render the shipped example shots (inputs generated procedurally with exact depth; outputs in renders/).
# Sets up the project's virtual environment on first use.
set -euo pipefail
cd "$(dirname "$0")"
tools/venv.sh lens-design
rays=.venv/bin/rays-vfx
.venv/bin/python example_shots/make_example.py

# 1. A still through a thin lens: 50 mm f/1.4 focused at 3 m.
$rays info example_shots/still/scene.exr
$rays render example_shots/still/scene.exr -o renders/example/scene_50mm_f1.4_3m.exr \
  --focal-length-mm 50 --fstop 1.4 --focus-distance-m 3 --sensor-width-mm 36

# 2. The rack focus: the USD camera's keyed focus pulls from the toy (1.2 m) to the figure (3.5 m) over 48 frames.
$rays render example_shots/tin_toy/shot.usda
$rays contact-sheet renders/tin_toy/tin_toy.####.exr --frames 1001-1048 -o renders/tin_toy/contact_sheet.png

# 3. Patients: the vision-simulation room and a tumbling-E chart at 6 m, one USD eye each.
for patient in AberrationFree Astigmatic PreLASIK PostLASIK Keratoconus; do
  $rays render example_shots/room/room.usda --eye-prim /Patients/$patient -o renders/room/$patient.exr
  $rays render example_shots/snellen/snellen.usda --eye-prim /Patients/$patient -o renders/snellen/$patient.exr
done

# 4. A real lens design: point lights across the field through a double Gauss f/2 prescription (traced with
#    rayoptics), focused at 0.8 m: its own spherical aberration, colour and cat-eye vignetting towards the corners.
$rays render example_shots/double_gauss/lights.exr -o renders/double_gauss/bokeh_across_the_field.png \
  --focal-length-mm 50 --fstop 2 --focus-distance-m 0.8 --sensor-width-mm 24 \
  --lens-design example_shots/double_gauss/double_gauss_f2.seq

# 5. Monovision: a presbyope's stereo pair, the right eye corrected for distance and the left for near (+1.50 add).
$rays render example_shots/monovision/monovision.usda

# 6. One eye's DPSF bank, with its contact sheet and wavefront/MTF plot beside it.
$rays dpsf --eye keratoconus --pupil-mm 5 --fov-deg 46 --width-px 640 --focus-distance-m 2 \
  -o renders/room/keratoconus_bank.exr
echo "done: renders/example, renders/tin_toy (see contact_sheet.png), renders/room, renders/snellen, renders/double_gauss, renders/monovision"
