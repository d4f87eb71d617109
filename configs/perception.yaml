# Perception (perception/): one section per stage, each naming its backend.
# Lengths in metres, disparities and windows in pixels, densities in kg/m^3.
format_version: 1
depth:
  backend: sgbm            # OpenCV StereoSGBM; or mccnn: learned MC-CNN cost + SGM, needs
                           # pip install 'demobridge[stereo]' (docs/perception.md)
  num_disparities: 128     # search range, a multiple of 16
  block_size: 5
  uniqueness_ratio: 10
  speckle_window_px: 100   # speckle filter: blobs smaller than this are removed ...
  speckle_range_px: 2      # ... when their disparity varies by at most this
  lr_max_diff_px: 1        # left-right consistency check
  wls: false               # WLS filtering; needs cv2.ximgproc (opencv-contrib), else an error
  wls_lambda: 8000.0
  wls_sigma: 1.5
  min_depth_m: 0.1
  max_depth_m: 5.0
  min_texture: 4.0         # grey-level std over the block below which a pixel gets no depth
                           # (SGBM fills plain surfaces in from their edges, centimetres off;
                           # costs 16 points of density on Middlebury aloe, 0 for none)
  mccnn_model: fast_dw     # mccnn only: the wheel's ONNX network (fast_dw, or fast_int8)
  mccnn_p1: 0.4            # mccnn only: SGM penalties on its cost (1 - cosine, 0..2) for a
  mccnn_p2: 2.0            # 1 px / larger disparity step (chosen on Motorcycle, not Aloe)
  mccnn_paths: 8           # mccnn only: SGM aggregation paths, 4 or 8
table:
  iterations: 400          # RANSAC hypotheses
  inlier_m: 0.004
  max_points: 20000        # depth points sampled for the fit
  seed: 0
  size_xy_m: [1.2, 0.8]    # the table box written into the scene spec
masks:
  backend: grabcut
  iterations: 5
  click_box_px: 60         # a click prompt seeds a box this wide around it
  depth_edge_m: 0.03       # depth jumps larger than this cut the mask
  min_pixels: 50           # fewer mask pixels than this is an empty mask
geometry:
  backend: library         # library (a --object mesh per object) or reconstruct
  density_kg_m3: 400.0     # mass = closed volume x density (a light hollow household object)
  yaw_steps: 36            # coarse yaw search before ICP
  icp_iterations: 30
  max_correspondence_m: 0.02
  max_mesh_extent_m: 2.0   # a mesh whose bounding box exceeds this is not in metres
  round_ratio: 0.8         # reconstruct: footprint eigenvalue ratio above this is revolved
  model_points: 3000       # surface samples of the model for ICP
  rest_tolerance_m: 0.015  # a first fit this near the table is refined standing on it
tracking:
  icp_iterations: 15
  max_correspondence_m: 0.015
  min_fitness: 0.5         # share of the depth points taken within max_correspondence_m of the model
  max_residual_m: 0.008    # RMS point-to-plane residual of the inliers (stereo noise ~3 mm at 0.7 m)
  hand_clearance_m: 0.03   # depth points this close to a hand keypoint are dropped
  lost_after: 3            # gated frames in a row before re-detection
  min_points: 30
  search_radius_m: 0.15    # re-detection looks this far around the last good pose
  rotation_sigma_deg: 3.0  # prior on a frame's rotation (vs point_sigma_m per point): a turn
  point_sigma_m: 0.003     # the points do not observe (a hidden handle) stays put
  max_rotation_step_deg: 25.0  # a frame turning more than this from the prediction is invalid
  touch_m: 0.05            # a hand keypoint this near the object may be moving it ...
  rest_tolerance_m: 0.015  # ... else, this near the table, it is refined standing on it
  max_violation: 0.3       # free-space test: a pose whose camera-facing surface the camera sees
                           # through (depth farther than the model) this much is rejected
  violation_weight: 1.0    # its weight against the ICP cost when predictions compete
  bridge_s: 1.0            # a held object hidden this long follows the hand; then it is lost
  hand_silhouette: true    # drop the depth pixels the hand's 2D silhouette covers
  hand_colour: true        # ... and, in frames the detector misses, the pixels of the hand's colour
hands:
  backend: mediapipe       # or synthetic (reads hand_landmarks_2d.npz)
  options: {}
