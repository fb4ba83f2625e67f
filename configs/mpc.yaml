# Tactile MPC, tactile perception and the rub law (included by default.yaml and hardware.yaml).
# Parsed by bt_gripper.control.mpc_config (mpc), bt_gripper.perception.config (tactile) and
# bt_gripper.control.rub (rub). A missing key takes the value shown; an unknown key is an error.

# ---- tactile MPC: the paper's eq. 1-5 with Table II as defaults ----
mpc:
  c_desired_px: 5500          # contact-area setpoint, px of the 320x240 frame (Table II)
  q_c: 1.0                    # Q_c, cost per px^2 of contact-area error (Table II)
  q_v: 2.0                    # Q_v, cost per (mm/s)^2 of gripper velocity (Table II)
  q_a: 1.0                    # Q_a, cost per (mm/s^2)^2 of gripper acceleration (Table II)
  terminal_weight: 10.0       # P, factor on Q for the last predicted state, dimensionless (Table II)
  horizon: 30                 # N, prediction steps (30 x 1/60 s = 0.5 s) (Table II)
  k_c_px_per_mm: 50000.0      # K_c, contact area gained per mm of closing, px/mm (Table II)
  rate_hz: 60.0               # controller rate, Hz; the model step is 1/rate_hz s (Table II)
  area_unit_px: 1000.0        # px per internal contact-area unit (kilo-pixels: conditioning only)
  goal_lookahead_s: 0.04      # the goal is the plan's width this far ahead, s (WSG takes ~25 goals/s)
  goal_speed_floor_mm_s: 1.0  # lowest goal speed sent, mm/s (a WSG goal at speed 0 never moves)
  limits:                     # box constraints of the QP on every predicted step
    width_mm: [0.0, 68.0]     # gripper width p, mm (WSG 32 stroke)
    speed_mm_s: 10.0          # |v|, mm/s (LeTac-MPC's vel_max)
    accel_mm_s2: 30.0         # |a|, mm/s^2 (LeTac-MPC's acc_max)
  solver:                     # OSQP settings, used only when a limit is active
    max_iter: 1000            # iterations of the flat QP before the condensed retry, count
    condensed_max_iter: 4000  # iterations of that retry before the tick falls back, count
    eps_abs: 0.001            # absolute tolerance, in the QP's units
    eps_rel: 0.001            # relative tolerance, dimensionless
    check_termination: 25     # iterations between convergence checks, count
    polishing: false          # OSQP's active-set polish (prints on every solve when inactive)
    warm_starting: true       # start from the previous solution
  adaptation:                 # online estimate of true / modelled contact gain (not in the paper)
    enabled: true             # false: the fixed K_c of the paper
    rate: 0.5                 # weight of a new estimate in the log-average, 0..1
    min_ratio: 0.25           # lowest true / modelled gain accepted, dimensionless
    max_ratio: 4.0            # highest true / modelled gain accepted, dimensionless
    min_change_px: 1500.0     # modelled area change between two frames before they count, px
    min_contact_px: 300.0     # both frames need at least this contact area, px
  plausibility:               # measured areas that cannot be a contact are ignored (and counted)
    max_area_px: 40000.0      # more than this is most of the 76,800 px gel: a black/saturated frame, px
    max_rate_px_s: 1000000.0  # a change from the last accepted area faster than this, px/s

# ---- tactile perception (GelSight Mini, 320x240 frames) ----
tactile:
  mm_per_px: 0.0634           # gel mm per image px at 320x240 (GelSight Mini)
  reference_frames: 10        # no-contact frames averaged into the reference, count
  contact:                    # contact mask (see perception/contact.py and docs/tactile.md)
    method: difference        # difference (no calibration) or depth (needs calibration:)
    # calibration: default    # colour-to-slope table for method depth: a .npz made by
                              #   calibrate-tactile, default (the shipped GelSight Mini one)
                              #   or sim (the simulated sensor's; the sim backend needs it)
    threshold_grey: 7.0       # lowest smoothed magnitude in contact, grey levels summed over B, G, R
    noise_factor: 4.0         # noise floor: lower quartile + this many times its spread to the 5th pct
    relative_threshold: 0.4   # fraction of the local peak magnitude still in contact, 0..1
    local_max_px: 25          # window of that local peak, px (odd)
    smoothing_px: 2.0         # Gaussian sigma of the signed difference before the magnitude, px
    close_px: 9               # closing that joins rim fragments before filling, px (odd)
    min_blob_px: 240          # smallest contact region kept, px
    drift_compensation: true  # remove a robust quadratic illumination drift per channel first
    texture_grey: 6.0         # least fine texture (mean |detail|, B+G+R) of a broad imprint; 0: off
    markers: true             # fill the gel's dark markers (no effect on a gel without them)
    marker_contrast_grey: 20  # a marker is this much darker than its surroundings, grey levels
    marker_size_px: 21        # window of that comparison: a little over a marker's size, px (odd)
    marker_dilate_px: 5       # growth of each image's marker mask over the dots' halo, px (odd)
    depth_threshold_mm: 0.18  # method depth: indentation from which a pixel is in contact, mm
  card:                       # card edges and digit presence (see perception/card.py)
    blur_px: 5                # Gaussian blur of the raw difference image, px (odd)
    canny_low: 20.0           # Canny hysteresis low threshold, grey levels
    canny_high: 40.0          # Canny hysteresis high threshold, grey levels
    close_px: 5               # closing that joins a stroke's two flanks, px (odd)
    outline_min_px: 91        # straight edge runs this long are the card's border, px (odd)
    min_edge_px: 1000         # edge pixels needed before digits can be present, px
    extent_fraction: 0.01     # edge pixels ignored at each end of an extent, fraction
    digit_score_threshold: 0.5  # relief skewness from which the digit face is in contact
    digit_polarity: 1         # -1 if the LEDs darken their own side of the image

# ---- rub law: L = kp * p_stable + b (paper, singulation) ----
rub:
  kp: 0.2                     # stroke per mm of stable grip width, mm/mm (not in the paper: chosen so that
  b_mm: 2.0                   #   the contact stays on the gel, L/2 <= 5 mm even at a 41 mm grip)
  stroke_max_mm: 30.0         # longest stroke, mm (L12-R travel)
  small_object_width_mm: 15.0 # grips narrower than this also turn the servos inward, mm (paper)
  small_object_servo_deg: 10.0  # that inward turn of each servo, deg (<= 45)
