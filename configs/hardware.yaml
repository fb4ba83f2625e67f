# The real cell: UR5e + WSG 32 + two fingers (Actuonix L12-R 30 mm + RDS3235 servo each) on a
# Pololu Maestro + GelSight Mini on the left fingertip.
#   python main.py --tree singulation.yaml --config configs/hardware.yaml
#   python main.py check-hardware --config configs/hardware.yaml   (add --move to move anything)
# The addresses below are the cell's own (192.168.x). Tests and benchmarks never use this file:
# they point every driver at a fake peer on 127.0.0.1 or a pty.
# It is layered over configs/default.yaml (read first on every run): the MPC, perception and
# rub settings, the object catalogue and the rice come from there; the keys here win.

backend: real           # sim | real
rate_hz: 60             # default tick rate of trees that do not set rate_hz
seed: 0                 # seeds anything random in the run (the real cell itself is not seeded)

records:
  dir: runs             # run records go to runs/<UTC stamp>-<tree>/ unless --record/--no-record

trees:
  path: [trees]         # search path for tree files named without a path (relative to the repo)

faults: []              # fault injection exists in the simulated cell only; keep empty here

# The WSG 32 moves no slower than 5 mm/s (its 0x53 limits; the driver refuses slower goals):
# the grasp MPC's slowest goal must not be below that (the simulated gripper has no minimum).
mpc:
  goal_speed_floor_mm_s: 5.0      # slowest goal speed the MPC sends, mm/s (the WSG 32: 5)

# ---- safety limits and named poses: the same keys as configs/default.yaml ----

# Safety limits: every command passes these before any driver sees it. A command outside
# them is refused (SafetyLimitError naming the key below), never clamped. The drivers also
# refuse what the devices themselves cannot do (the WSG's limits are read at connect time).
limits:
  arm:
    workspace_mm:                  # box the TCP (fingertip centre) must stay in, base frame
      x: [-650.0, 100.0]           # [min, max] in mm along the base x axis
      y: [-800.0, -150.0]          # [min, max] in mm along the base y axis
      z: [0.5, 600.0]              # above the table plane (z = 0)
    max_speed_mm_s: 250.0          # TCP speed of linear moves
    max_accel_mm_s2: 1200.0        # TCP acceleration of linear moves
    joint_deg: [-360.0, 360.0]     # range of every joint of joint moves
    max_joint_speed_deg_s: 60.0    # joint moves
    max_joint_accel_deg_s2: 120.0  # joint moves
  gripper:
    width_mm: [0.0, 68.0]          # WSG 32 opening (stroke 68 mm; 0x53 reports the real one)
    max_speed_mm_s: 400.0          # WSG 32 finger speed
    max_reading_age_s: 0.5         # an older reading is a silent gripper (device fault, exit 3)
  fingers:
    stroke_mm: [0.0, 30.0]         # L12-R linear actuators, 30 mm stroke
    angle_deg: [-45.0, 45.0]       # RDS3235 servos, working range during contact

# Named poses [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]: UR base frame, TCP at the
# fingertips' centre, orientation as a rotation vector in degrees (180, 0, 0 = pointing down).
# Teach these on the real cell; the values are those of the simulated layout.
poses:
  home: [-300.0, -400.0, 300.0, 180.0, 0.0, 0.0]           # start and end of every task
  above_bin: [-400.0, -500.0, 150.0, 180.0, 0.0, 0.0]      # over the rice bin's centre
  above_card: [-150.0, -520.0, 60.0, 180.0, 0.0, 0.0]     # over the card's start area
  card_reader: [-150.0, -300.0, 120.0, 180.0, 0.0, 0.0]   # over the reader's slot
  place_a: [-250.0, -680.0, 80.0, 180.0, 0.0, 0.0]        # drop-off A
  place_b: [-350.0, -680.0, 80.0, 180.0, 0.0, 0.0]        # drop-off B

# ---- the real devices (backend: real); parsed by drivers/real.py and the drivers ----
real:
  # UR5e through ur_rtde (RTDE 30004, dashboard 29999, control script upload).
  arm:
    host: 192.168.1.10             # the UR controller's address (PolyScope: Settings > Network)
    rtde: ur_rtde                  # ur_rtde = the real library; standin = drivers.fakes stand-in
    frequency_hz: -1               # RTDE rate; -1 = auto (500 Hz on e-Series)
    control_flags: [UPLOAD_SCRIPT] # RTDEControlInterface flags (UPLOAD_SCRIPT, USE_EXT_UR_CAP,
                                   #   VERBOSE, UPPER_RANGE_REGISTERS, NO_WAIT, CUSTOM_SCRIPT,
                                   #   NO_EXT_FT, DISABLE_REMOTE_CONTROL_CHECK)
    receive_variables:             # RTDE outputs subscribed by the receive interface ([] = all)
      [timestamp, actual_q, actual_TCP_pose, actual_TCP_speed, actual_TCP_force,
       robot_mode, safety_mode, safety_status_bits, runtime_state]
    connect_timeout_s: 10.0        # each interface must connect (and start its script) by then
    stale_after_s: 0.1             # readings fail (StaleSensorError) if RTDE data stops changing
    reconnect_attempts: 3          # after a lost link: reconnect tries before giving up
    reconnect_interval_s: 1.0      # at most one reconnect try per this interval
    stop_decel_mm_s2: 1000.0       # deceleration of stop() and of replacing a running move
    stop_decel_deg_s2: 120.0       # deceleration of joint stops
    moving_speed_mm_s: 1.0         # is_moving() is also true while the TCP moves faster

  # Weiss WSG 32, binary protocol over TCP (the text GCL interface must be off in its web UI).
  gripper:
    host: 192.168.1.20             # the gripper's address (factory default 192.168.1.20)
    port: 1000                     # its command port (factory default 1000)
    connect_timeout_s: 2.0         # TCP connect deadline
    io_timeout_s: 0.5              # deadline of every write and of every one-answer command
    motion_timeout_s: 10.0         # a motion's final answer must arrive by then
    command_mode: script           # script = width goals through the gripper-side Lua script's
                                   #   custom commands (20-30 Hz); falls back to move when no
                                   #   script answers. move = plain 0x21 moves (coalesced).
    script_measure_id: 176         # custom command id (0xB0) the script registers for measuring
    script_position_id: 177        # custom command id (0xB1) the script registers for goals
    goal_rate_hz: 20.0             # at most this many width goals per second reach the gripper
    goal_tolerance_mm: 0.01        # a new goal closer than this to the last one is not resent
                                   #   (0.1 stalls the grasp MPC: near contact its goals move
                                   #   by less than that, found on the emulated cell)
    stop_on_block: true            # moves end with E_AXIS_BLOCKED on contact (false: clamp)
    update_mode: auto              # auto = the gripper pushes width/speed/force periodically;
                                   #   poll = the driver asks at poll_hz
    update_period_ms: 10           # auto: period of width/speed/force pushes (state: 4x this)
    poll_hz: 15.0                  # poll: rate of the getters
    stale_after_s: 0.5             # state() fails (StaleSensorError) beyond this reading age
    acceleration_mm_s2: null       # set at connect (null = leave the gripper's setting)
    force_limit_n: null            # grasping force limit set at connect (null = leave it)
    acknowledge_fast_stop_on_connect: true  # clear a FAST STOP left by an unannounced
                                   #   disconnect (a crashed run); false = refuse to connect
    home_on_connect: false         # run a homing when connecting

  # Fingers: Pololu Maestro (USB Dual Port mode, Command Port), compact protocol.
  fingers:
    port: /dev/ttyACM0             # the Command Port (or /dev/serial/by-id/..., or a pyserial URL)
    baudrate: 115200               # ignored by the Maestro in USB Dual Port mode
    io_timeout_s: 0.2              # deadline of every write and every reply
    poll_hz: 10.0                  # error-register and pulse polling rate
    limit_deg: 45.0                # servo working range +-limit_deg
    linear_speed_mm_s: 12.0        # L12-R speed for the position estimate (100:1 gearing)
    rotation_speed_deg_s: 260.0    # RDS3235 loaded speed for the angle estimate
    channel_min_us: 992.0          # the Maestro's channel Min (it limits targets to it)
    channel_max_us: 2000.0         # the Maestro's channel Max (widen both in Control Center)
    maestro_speed: 0               # Maestro speed limit, (0.25 us)/(10 ms); 0 = unlimited
    maestro_acceleration: 0        # Maestro acceleration limit, 0-255; 0 = unlimited
    initial_mm: 0.0                # extension commanded at connect
    initial_deg: 0.0               # angle commanded at connect
    tolerance_mm: 0.1              # is_moving() is false within this of the target
    tolerance_deg: 0.5             # likewise for the angles
    left:
      linear_channel: 0            # Maestro channel of the left L12-R
      rotation_channel: 2          # Maestro channel of the left RDS3235
      linear: {min_us: 1000.0, max_us: 2000.0, stroke_mm: 30.0}  # retracted, extended pulses
      rotation: {centre_us: 1500.0, us_per_deg: 10.4, sign: 1}    # 0 deg pulse, slope, direction
    right:
      linear_channel: 1            # Maestro channel of the right L12-R
      rotation_channel: 3          # Maestro channel of the right RDS3235
      linear: {min_us: 1000.0, max_us: 2000.0, stroke_mm: 30.0}  # as left; calibrate per unit
      rotation: {centre_us: 1500.0, us_per_deg: 10.4, sign: -1}   # mirrored mounting

  # GelSight Mini (UVC camera, MJPG 3280x2464 only), read through OpenCV.
  tactile:
    source: GelSight_Mini          # a /dev/v4l/by-id name fragment (the -video-index0 node is
                                   #   picked), a /dev path, a device index, a video file or
                                   #   an image folder (replaying a recorded session)
    width_px: 320                  # delivered frame width
    height_px: 240                 # delivered frame height
    crop_fraction: 0.15            # cut from each border before resizing (legacy SDK: 1/7)
    crop_extra_top_px: 0           # extra rows cut at the top (legacy SDK: 2)
    discard_frames: 10             # dark frames after opening, dropped
    fps: 25.0                      # nominal frame rate (Linux V4L2 delivers about 18-25)
    mm_per_px: 0.0634              # gel size of one pixel at 320x240
    stale_after_s: 0.25            # latest() fails (StaleSensorError) beyond this frame age
    open_timeout_s: 5.0            # the first frame must arrive by then
    max_read_failures: 25          # consecutive failed reads that count as unplugged
    loop: false                    # recordings: start again at the end (false: stall there)
    pace: true                     # recordings: deliver at fps (false: as fast as decoded)
    fourcc: MJPG                   # capture format requested from the camera
    capture_width_px: null         # requested capture size (the Mini ignores it)
    capture_height_px: null        # likewise for the height
    frame_health:                  # camera faults (drivers/frame_health.py), in frame periods
      periods: 5                   # frozen (same number or same image), black or saturated
      watch_periods: 5             # while no skill reads the camera: one frame every N periods
      startup_frames: 15           # dark frames numbered below this are start-up frames
      dark_mean_grey: 8.0          # mean grey below this: a black frame
      saturated_grey: 250.0        # a pixel at or above this is saturated
      saturated_fraction: 0.9      # more saturated pixels than this: a saturated frame
      frozen_diff_grey: 0.05       # mean |difference| to the previous frame at most this: frozen
