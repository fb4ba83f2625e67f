# The credit card of the paper's second task (section IV-B and V-B) in the simulated cell.
# Included by default.yaml. The physics that uses
# each field is described in drivers/sim/card/model.py (the scoop's free-body model, eqs. 7 to
# 10, in drivers/sim/card/physics.py). The values describe the card, the nail and the contacts;
# none is tuned to reach a success rate.

poses:
  # The calibration press (trees/calibrate_card.yaml): the open jaws either side of the card
  # reader's body, 7 mm beyond its +x end, the TCP 25 mm below its top, so the gel sees the body's
  # corner; taught with the reader (configs/default.yaml sim.cell.card_reader: body 90 x 30 x 60 mm
  # under the opening at [-150, -300, 60]).
  reader_corner_above: [-98.0, -300.0, 120.0, 180.0, 0.0, 0.0]
  reader_corner: [-98.0, -300.0, 35.0, 180.0, 0.0, 0.0]
  # Over the reader's slot with room for a card hanging up to 6 mm lower than drawn (the gel's
  # mounting offset, the grasp found by touch): card_reader (default.yaml) 6 mm higher.
  card_reader_clear: [-150.0, -300.0, 126.0, 180.0, 0.0, 0.0]

sim:
  card:
    present: true                  # put the card on the table (false: a cell without a card)
    size_mm: [85.5, 54.0]          # the paper's 3D-printed card: long x short edge, mm (ISO ID-1)
    thickness_mm: 0.8              # the card's body, mm (the paper's h)
    emboss_thickness_mm: 1.2       # over the raised digits, mm: what the fingers close on
    mass_g: 5.0                    # PLA card: 85.5 x 54 x 0.8 mm at 1.24 g/cm^3 plus the digits, g
    mu_nail: 0.3                   # mu_1 (eq. 8): PLA nail on the card's PLA edge, static, dimensionless
    mu_table: 0.35                 # mu_2 (eq. 8): PLA card on the table, static, dimensionless
    nail_tip_below_tcp_mm: 1.5     # nail geometry: its tip protrudes this far below the fingertip
                                   #   centre (the TCP), mm; the contact height d = TCP height - this
                                   #   (the scoop skill's skills.scoop.nail_tip_below_tcp_mm must
                                   #   equal it)
    gel_center_above_tcp_mm: 22.0  # the gel's centre above the fingertip centre, mm (GelSight Mini
                                   #   finger: the gel sits behind the tip; estimate)
    start_center_mm: [-170.0, -520.0]  # nominal card centre on the table (x, y), base frame, mm:
                                   #   20 mm left of above_card along the card's long edge
    start_range_mm: [12.0, 4.0]    # seeded start offset within +- these (x along the long edge, y), mm
    digits_up_probability: 0.5     # chance that the digit face lies up, 0..1
    settle_lift_mm: [0.0, 4.0]     # how far the turned-up card's lower edge comes to rest above the
                                   #   table between nail and gel (seeded, uniform), mm
    finger_move_tolerance_mm: 0.3  # GelSight finger actuator travel during the scoop that lets the
                                   #   card slide away, mm
    finger_move_tolerance_deg: 2.0 # and servo travel, deg
    pin_gap_mm: 0.5                # opening beyond the card's thickness at which the fingers still
                                   #   pin it (it pivots about the gel's centre), mm
    stand_gap_mm: 4.0              # opening beyond the thickness at which a standing card still
                                   #   leans on the fingers; wider, it falls over, mm
    push_slip: [0.0, 0.1]          # share of a push's travel by which the sliding fingers drag the
                                   #   standing card along (seeded per push, uniform), 0..1
    settle_max_tilt_deg: 20.0      # a swinging card landing tilted by at most this squares onto
                                   #   its edge; more, it tips over, deg
    swing_speed_deg_s: 360.0       # how fast a pinned card swings to hang under gravity, deg/s
    card_stiffness_n_per_mm: 200.0 # the card's own stiffness across its thickness, N/mm
    gel_press_mm: 0.15             # how deep a held card's face presses into the gel, mm
    slot_face: "-y"                # the reader takes the digit face toward its -y side (the side the
                                   #   tree's approach brings the gel to); the other face jams
    slot_edge: left                # ... and the card's left edge (before the first digit) leading;
                                   #   another edge jams (a chip reader takes one edge, one face:
                                   #   card_world.md section 6, ISO/IEC 7816-2 contact position)
    variance: true                 # draw the real cell's variance per trial from spread: below (seeded
                                   #   by the trial); --set sim.card.variance=off: the nominal world
    spread:                        # sources: ../shared/reference/card_world.md ([D] data sheet or
                                   #   standard, [M] measurement, [E] estimate widened as a prior)
      tcp_error_mm: 1.0            # TCP calibration after a user's 4-point teach: 0.5-2 mm without a
                                   #   sharp reference point [M] (card_world.md section 1)
      repeatability_mm: 0.03       # UR5e pose repeatability +-0.03 mm, ISO 9283 [D]
      gel_offset_mm: [2.0, 2.0]    # GelSight mounting offset on a printed finger, unknown to the
                                   #   skills: [E] +-0.2-0.3 mm FDM tolerance, widened to the issue's
                                   #   "a few mm" (a re-mounted or swapped finger)
      mm_per_px_error: 0.05        # user's mm/px estimate: +-3-8 % (1 sigma ~3 %) [E]; an 8 % axis
                                   #   disagreement measured (FOTS issue #4) [M]
      start_range_mm: [12.0, 3.0]  # the card's start under the gripper: x (along the long edge) up to
                                   #   where the fingers still lie on it (85.5/2 - 10 - 20 of the start's
                                   #   offset from above_card), y as far
                                   #   as a 68 mm WSG stroke clears a 54 mm card turned by yaw_deg, mm
      yaw_deg: 5.0                 # start yaw: the paper's "random initial pose"; a 68 mm opening
                                   #   clears a 54 x 85.5 mm card up to about this, deg
      thickness_mm: [0.68, 0.84]   # ISO/IEC 7810 ID-1: 0.76 +- 0.08 mm [D]
      emboss_relief_mm: [0.30, 0.46]  # ISO/IEC 7811-1 relief <= 0.46 mm [D]; the paper's card 0.4 mm [P]
      mu_nail_factor: [0.67, 1.67] # times mu_nail: 0.2-0.5 at 0.3; PVC-PLA (card on the printed nail)
                                   #   0.3-0.5 [E], widened (a sweep over mu_nail moves the range)
      mu_table_factor: [0.57, 1.71]  # times mu_table: 0.2-0.6 at 0.35; PVC-wood/laminate table 0.3-0.5
                                   #   [E], widened (below the nail's in some trials: card_world.md
                                   #   section 7's guidance)
      nail_height_error_mm: 0.1    # the table height taught by touching it with the nail: [E] of the
                                   #   order of the L12's +-0.1 mm repeatability
      push_slip: [0.0, 0.15]       # share of a push by which the sliding fingers drag the standing
                                   #   card: [E] from the pads' friction (PVC-silicone 0.8-2.0) against
                                   #   the card's on the table
      release_slip_mm: 0.5         # a release lets the card shift along the fingers by up to this:
                                   #   [E] the L12-R's 0.1-0.25 mm backlash and the gel's shear
