# cgavs estimate: per-image vision settings (cgavs/io/estimate_config.py validates them).
# Unknown keys and wrong types are errors. The command line overrides: --color NAME,
# --hsv-lower H,S,V --hsv-upper H,S,V (OpenCV ranges: H 0-179, S/V 0-255; lower H > upper H
# wraps through red). Lengths in pixels of the undistorted image, angles in degrees.
# Every number has a range, shown at the end of its comment ([lo, hi]; '(' excludes lo):
# the vision code's memory and time grow with them (cgavs/io/estimate_config.py, _BOUNDS),
# and a vote may have at most 2001 angle bins and 2e6 (angle bins x points) cells
# (fine/tracking window: 2 window / theta_step_deg + 1 bins on max_points pixels; coarse:
# 180 / coarse_theta_step_deg bins on coarse_max_points pixels).
# The values below are the built-in defaults.

segmentation:
  color: red                      # preset: red, orange, yellow, green, cyan, blue, magenta (ignored if hsv_lower/upper set)
  hsv_lower: null                 # [H, S, V] lower bound
  hsv_upper: null                 # [H, S, V] upper bound
  open_px: 3                      # opening kernel (pixels, 0: off); [0, 51]
  close_px: 5                     # closing kernel (pixels, 0: off); [0, 51]
  min_area_px: 200                # smallest component accepted (pixels); [1, 1e+10]
  component: nearest              # largest, or nearest to the previous frame's centre (among those of >= 10 % of its area)
  coarse_first: true              # find the object at half resolution, then segment its box

edges:
  method: canny                   # edge operator
  source: mask                    # edges of the binary mask, or of the masked grey image
  canny_low: 50.0                 # Canny low threshold; [0, 2000]
  canny_high: 150.0               # Canny high threshold; [0, 2000]
  sobel_threshold: 0.25           # Sobel: fraction of the largest gradient magnitude; (0, 1]
  subpixel: true                  # move edge pixels to the colour-gradient maximum across the edge
  subpixel_sigma: 1.0             # Gaussian smoothing before the sub-pixel search (pixels); [0, 10]

symmetry:
  theta_step_deg: 0.5             # fine angle bin (degrees); [0.01, 45]
  r_step: 1.0                     # r bin (pixels); [0.25, 100]
  row_width: 1.0                  # width of the rotated rows in which pixels are paired (pixels); [0.1, 4]
  min_pair_dist: 5.0              # pairs closer than this are not voted (pixels); [0, 100000]
  max_pair_dist: 1000.0           # pairs further apart than this are not voted (pixels); (0, 100000]
  gradient_power: 1.0             # exponent of the mirror weight of the gradient angles (0: off); [0, 10]
  min_edge_angle_deg: 20.0        # a pixel pairs only across rows its edge crosses at least this steeply (deg); [0, 90]
  blur_sigma: 1.0                 # Gaussian blur of the accumulator before peak picking (bins); [0, 10]
  max_points: 5000                # more edge pixels than this: a uniform subsample is voted (and reported); [10, 20000]
  coarse_theta_step_deg: 3.0      # angle bin of the global coarse pass (degrees); [0.1, 45]
  coarse_row_width: 2.0           # row width of the coarse pass (pixels); [0.1, 4]
  coarse_r_step: 2.0              # r bin of the coarse pass (pixels); [0.25, 100]
  coarse_max_points: 600          # at most this many pixels in the coarse pass (uniform subsample); [10, 20000]
  coarse_min_points: 600          # the coarse pass keeps 1/coarse_row_width of the pixels, but at least this many; [10, 20000]
  coarse_band: 0.3                # coarse pass: only pairs with midpoints within this x rms radius of a line through the centroid (0: all); [0, 10]
  coarse_candidates: 4            # coarse peaks refined by a fine pass; [1, 50]
  coarse_keep_ratio: 0.3          # a further coarse peak is a candidate only with this fraction of the best votes; (0, 1]
  fine_window_deg: 2.0            # half width of each fine pass around a coarse peak (degrees); [0, 90]
  fine_band: 8.0                  # fine pass: only pairs with midpoints this close to the coarse line (px, 0: all); [0, 1000]
  refine: homology                # none | midpoints (line through the winning pairs' midpoints) | homology (then minimise the perspective mirror distance, see cgavs/vision/refine.py)
  rerank: homology                # none | reflection | homology: pick the candidate line whose mirror map (plain or perspective) best maps the edges onto themselves
  rerank_cap: 2.0                 # distance cap of the mirror-map cost (pixels); (0, 100]
  min_score: 0.05                 # a peak with a lower normalised score gives status no_symmetry; [0, 1]
  search_span_deg: 9.0            # refinement also starts from the best line of a grid +- this around the vote's line (deg, 0: off); [0, 90]
  search_span_px: 12.0            # ... and +- this shift of it (pixels); [0, 100]
  search_min_cost: 0.6            # ... only when the line refined from the vote costs more than this (pixels, 0: always); [0, 100]
  polish_cap: 0.75                # cost cap of a last, finer refinement (pixels, 0: off); [0, 100]

tracking:
  theta_window_deg: null          # search only +- this around the previous frame's angle; (0, 90] or null
  hold_window: true               # keep the result inside the window (false: the window only seeds the search)
  reacquire_cost: 0.6             # held window: above this mirror cost (px) also search globally, keep the cheaper line (null: never); [0, 100] or null

plate:                            # thick plates (cgavs/vision/plate.py, docs/vision.md)
  enabled: true                   # find the object's dominant flat face and refit both lines on its outline under one mirror plane
  min_face_share: 0.7             # the face covers at least this share of the object in both images (else: not a plate, nothing changes); (0, 1]
  band_sigmas: 4.0                # the face's brightness band around its fitted plane, in noise sigmas; (0, 100]
  rounds: 2                       # refits of the two lines, each under the mirror plane of the lines before; [1, 10]
  cap: 2.0                        # cap of the face's mirror cost (pixels); (0, 100]

occlusion:                        # occluders in front of the object (cgavs/vision/occlusion.py, docs/vision.md)
  enabled: true                   # second search on an occluder-aware mirror cost when the line is poorly matched
  min_cost: 1.0                   # look for an occluder only above this mirror cost of the line (pixels); [0, 100]
  min_field_cost: 0.7             # search again only if the line costs more than this on the occluder-aware field (pixels); [0, 100]
  margin: 0.2                     # keep the second line if it is cheaper by more than this there (pixels); [0, 100]
  min_turn_deg: 3.0               # ... and turned by at least this from the first line (degrees); [0, 90]

diagnostics:
  keep_mask: true                 # return the component mask (for overlays)
