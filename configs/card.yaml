# The credit card of the paper's second task (section IV-B and V-B): the card in the simulated
# cell and the settings the card skills share. Included by default.yaml. The physics that uses
# each field is described in drivers/sim/card/model.py (the scoop's free-body model, eqs. 7 to
# 10, in drivers/sim/card/physics.py). The values describe the card, the nail and the contacts;
# none is tuned to reach a success rate.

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

# Settings of the card skills (skills/card/) on this cell.
skills:
  scoop:
    table_z_mm: 0.0                # table plane in the base frame, mm (on hardware: measured once)
    nail_tip_below_tcp_mm: 1.5     # must equal sim.card.nail_tip_below_tcp_mm in the sim
