#!/bin/sh
# make run: the main job on the sim board (this revision: the board's
# per-frame loop on rendered frames, then the host tool on the independent
# POV-Ray frame), each ending with its accuracy against ground truth.
set -e
B=build/bin
echo "== sim board: 20 frames of 12 spheres on a moving stage, exact correction"
$B/ballcal-fw --frames 20
echo
echo "== host: the seed's correction workflow on rendered stage frames (docs/correction.md)"
$B/ballcal sphere workflow-demo --out build/workflow
echo
echo "== host: ballcal sphere detect on the POV-Ray sample (tests/data/povray)"
$B/ballcal sphere detect tests/data/povray/spheres_a.png --camera tests/data/povray/spheres_a.camera.yaml
$B/ballcal sphere detect tests/data/povray/spheres_a.png --camera tests/data/povray/spheres_a.camera.yaml --json \
    > build/run_povray.jsonl
$B/ballcal sphere score build/run_povray.jsonl --truth tests/data/povray/spheres_a.truth.json
