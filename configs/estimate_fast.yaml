# cgavs estimate, fast preset: the defaults of configs/estimate.yaml (every key not given here)
# without the two steps that mend the tail of the 3D axis error:
#   plate     - thick plates' lines refitted on their flat face under one mirror plane
#   occlusion - a second search on an occluder-aware mirror cost for poorly matched lines
# About 15 % less CPU per pair; on the 480 synthetic frames of bench/estimate_accuracy.py
# (rigs 1-12) the 3D axis p95 is 4.8 deg instead of 2.8 (docs/estimate.md, Speed).
#   cgavs estimate scenes/ --calib calib.yaml --config configs/estimate_fast.yaml -o refs.csv

plate:
  enabled: false
occlusion:
  enabled: false
