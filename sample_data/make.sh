#!/bin/sh
# Rebuild sample_data/ from scratch with cgavs's own renderer (deterministic: same bytes
# for the same cgavs/OpenCV versions). Run from anywhere: sh sample_data/make.sh
#
#   rig.yaml          a plausible 640x480 stereo rig (its exact calibration)
#   calibration/      15 chessboard stereo pairs (9x6 inner corners, 25 mm) + truth.yaml
#   scenes/           20 stereo pairs of a red symmetric object + truth.json
#   log/scenes.mcap   5 frames: left raw sensor_msgs/Image, right JPEG CompressedImage,
#                     one right frame dropped; log/truth.json is its truth
set -eu
cd "$(dirname "$0")"
cgavs synth rig rig.yaml --seed 1
cgavs synth calibration calibration --rig rig.yaml --board chessboard --views 15 --seed 1 \
    --format jpg --quiet
cgavs synth scenes scenes --rig rig.yaml --count 20 --seed 1 --colour red --format jpg --quiet
cgavs synth scenes log --rig rig.yaml --count 5 --seed 2 --colour red --format jpg --mcap --quiet
du -sh . calibration scenes log
