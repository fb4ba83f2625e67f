# The simulated cell: read first on every run (each --config file is layered over it, changing
# only the keys it names), so a fresh clone runs with no hardware. Files named under `include:`
# are merged first (paths relative to this file); keys here win. Every value here is the one
# default of its key (docs/configuration.md says which keys default in code instead).
include: [mpc.yaml, objects.yaml, card.yaml]

backend: sim            # sim | real
rate_hz: 60             # default tick rate of trees that do not set rate_hz
seed: 0                 # seeds the simulated cell (noise, object placement, faults)

records:
  dir: runs             # run records go to runs/<UTC stamp>-<tree>/ unless --record/--no-record

trees:
  path: [trees]         # search path for tree files named without a path (relative to the repo)

# Fault injection (simulated cell): a list of {kind, at_s} or {kind, probability}; --fault adds to it.
#   at_s: tree time the fault starts; probability: starts at random, this many times per second
#   on average (seeded); optional duration_s: it ends after that long (default: lasts the run).
#   kinds: gripper_link_drop, finger_serial_timeout, camera_stall, black_frames,
#          duplicated_frames, arm_protective_stop
#   e.g. [{kind: camera_stall, at_s: 3.0, duration_s: 0.5}]; CLI: --fault camera_stall@3+0.5
faults: []

# Bounds of every file and count the commands read (inputs:, checked before parsing or
# decoding) have their defaults in bt_gripper/inputs.Caps (docs/configuration.md lists them);
# an input above one is refused naming the key: raise it with --set inputs.KEY=N.

# ---- device layer: limits, poses, simulated cell (owned by the device layer) ----

# Safety limits: every command passes these before any driver sees it. A command outside
# them is refused (SafetyLimitError naming the key below), never clamped.
limits:
  arm:
    workspace_mm:                  # box the TCP (fingertip centre) must stay in, base frame
      x: [-650.0, 100.0]
      y: [-800.0, -150.0]
      z: [0.5, 600.0]              # above the table plane (z = 0)
    max_speed_mm_s: 250.0          # TCP speed of linear moves
    max_accel_mm_s2: 1200.0        # TCP acceleration of linear moves
    joint_deg: [-360.0, 360.0]     # range of every joint of joint moves
    max_joint_speed_deg_s: 60.0    # joint moves
    max_joint_accel_deg_s2: 120.0  # joint moves
  gripper:
    width_mm: [0.0, 68.0]          # WSG 32 opening (stroke 68 mm)
    max_speed_mm_s: 400.0          # WSG 32 finger speed
    max_reading_age_s: 0.5         # an older reading is a silent gripper (device fault, exit 3)
  fingers:
    stroke_mm: [0.0, 30.0]         # L12-R linear actuators, 30 mm stroke
    angle_deg: [-45.0, 45.0]       # RDS3235 servos, working range during contact

# Named poses [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]: UR base frame, TCP at the
# fingertips' centre, orientation as a rotation vector in degrees (180, 0, 0 = pointing down).
poses:
  home: [-300.0, -400.0, 300.0, 180.0, 0.0, 0.0]
  above_bin: [-400.0, -500.0, 150.0, 180.0, 0.0, 0.0]      # over the rice bin's centre
  above_card: [-150.0, -520.0, 60.0, 180.0, 0.0, 0.0]     # over the card's start area
  card_reader: [-150.0, -300.0, 120.0, 180.0, 0.0, 0.0]   # over the reader's slot
  place_a: [-250.0, -680.0, 80.0, 180.0, 0.0, 0.0]        # drop-off A
  place_b: [-350.0, -680.0, 80.0, 180.0, 0.0, 0.0]        # drop-off B

# The simulated cell (backend: sim). One world stepped by the runner's clock.
sim:
  arm:
    start_pose: home               # a name under poses: or a pose list
    joint_lever_mm: 500.0          # joint moves: TCP mm per rad of joint motion (sim only)
    tool_length_mm: 210.0          # flange to fingertip centre, for joint moves' kinematics
  gripper:
    command_rate_hz: 25.0          # script mode: the latest goal is sampled at this rate
    lag_s: 0.04                    # first-order time constant of the position loop
    max_speed_mm_s: 400.0          # mechanical speed limit
    max_width_mm: 68.0             # mechanical stroke
    start_width_mm: 60.0           # opening at start
    grasp_force_n: 20.0            # force limit while squeezing an object
  fingers:
    extension_speed_mm_s: 12.0     # L12-R 100:1 no-load speed (datasheet class; confirm part)
    servo_speed_deg_s: 260.0       # RDS3235 loaded speed (about 400 deg/s unloaded)
    stroke_mm: 30.0                # end stops of the linear actuators
    angle_range_deg: 180.0         # total servo travel (RDS3235-180): end stops at +-90 deg
  contact:
    gel_stiffness_n_per_mm: 15.0   # GelSight gel, linear approximation
    pad_stiffness_n_per_mm: 25.0   # soft dummy pad on the right finger
    gel_max_indent_mm: 1.5         # gel thickness: indentation saturates here
  tactile:
    fps: 25.0                      # GelSight Mini frame rate
    resolution_px: [320, 240]      # delivered frame size (width, height)
    mm_per_px: 0.0634              # at 320x240
    dark_frames: 10                # black frames right after start (the SDK flushes them)
    stale_after_s: 0.2             # latest() raises StaleSensorError beyond this frame age
    noise_sigma: 1.2               # grey levels, like the real sensor
    markers: false                 # dark marker dots on the gel
    # frame_health: thresholds of the camera faults (drivers/frame_health.py), shared with the
    #   real camera: their defaults are in drivers/frame_health.FrameHealthConfig
  cell:
    table_z_mm: 0.0                # table plane in the base frame
    collision_margin_mm: 2.0       # penetration into a solid that trips a protective stop
    bin:
      center_mm: [-400.0, -500.0]  # centre of the bin's floor (x, y), base frame
      size_mm: [135.0, 112.0, 55.0]  # inner length (x), width (y), height
      wall_mm: 2.0                 # wall and floor thickness
      rice_depth_mm: 30.0          # rice filled to this height above the floor
    card_reader:
      pose: [-150.0, -300.0, 60.0, 0.0, 0.0, 0.0]  # slot opening centre; rz turns the slot
      slot_mm: [56.0, 1.5]         # slot length (along the reader's x) and width
      body_mm: [90.0, 30.0, 60.0]  # reader block below the opening (x, y, z)
  scene: []                        # scene objects, e.g. [{type: sphere, radius_mm: 8}]
  # object: the object buried in the bin (--object NAME; none = empty bin): an entry of the
  #   objects: catalogue (objects.yaml, which sets the default) or a scene type with its defaults

# ---- skills: the settings the skills declare (skills.NAME.SETTING, skills.SETTING), e.g.
# skills.frame_wait_s or skills.classify.model_roots: their defaults are in the skills'
# declarations (python main.py skills lists them; docs/configuration.md too).

# ---- granular media (the singulation task's rice bin; owned by the task physics) ----
# surface_z_mm is what the skills use (insert_into_media); the rest describes the rice for the
# simulated cell (drivers/sim/objects/singulation.py). The sim refuses a surface_z_mm more than
# 1 mm away from its bin (sim.cell: table_z_mm + bin.wall_mm + bin.rice_depth_mm = 32 mm).
media:
  surface_z_mm: 32.0               # rice surface in the base frame, mm (on hardware: measured once)
  grain_size_mm: [6.5, 2.5, 2.0]   # long-grain rice, length x width x thickness, mm (typical milled grain)
  grain_relief_mm: 0.5             # how far a stuck grain stands proud of the object's surface into
                                   #   the gel, mm (a quarter of its thickness: the rest sinks into the
                                   #   soft gel and the object's surface film; estimate)
  grain_friction: 0.35             # friction through a layer of grains (they roll and slide), dimensionless
                                   #   (rice on smooth surfaces ~0.3-0.4, angle of repose ~20 deg)
  grain_packing: 0.5               # share of the trap area the grains of a full layer cover (random
                                   #   2D packing of elongated grains ~0.5-0.6), dimensionless
  bulk_density_kg_m3: 800.0        # raw rice bulk density 750-850 kg/m^3
  drag_coefficient: 3.0            # granular drag F = c * rho * g * depth * area on an object pulled
                                   #   up slowly (intrusion experiments: c ~ 2-5), dimensionless
  rub_removal_rate: 2.0            # a stroke of L mm on an object w mm wide dislodges a grain with
                                   #   probability 1 - exp(-rate * L / w) (times 1 - grain_adhesion):
                                   #   a stroke of half the width rolls the contact past most grains
  placement_jitter_mm: 3.0         # the object lies within this radius of the bin centre, mm (seeded)
  depth_jitter_mm: 1.0             # and its burial depth varies by +- this, mm (seeded)
