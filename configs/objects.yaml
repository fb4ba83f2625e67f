# The ten singulation objects of the paper's Table I, as the simulated cell models them.
# Included by default.yaml. Parsed by drivers/sim/objects/catalogue.py; the physics that uses
# each field is described in drivers/sim/objects/singulation.py. An unknown key is an error.
#
# The paper names the objects and gives two sizes (the small ones "around 10 mm", the golf
# ball 41 mm); everything else is a measured or typical value of such an object, stated with
# its source below. The values describe the objects; none is tuned to reach a success rate.
#
# Fields (all required unless marked optional):
#   shape              sphere | ellipsoid
#   size_mm            full lengths of the three principal axes, longest first, mm
#   irregularity       optional, 0..0.3: relative amplitude of lobes on an irregular surface
#                      (its width then varies with every rotation), dimensionless
#   mass_g             mass, g
#   stiffness_n_per_mm contact stiffness of the object itself (in series with gel and pad), N/mm
#   friction           static friction coefficient of the object's surface on the silicone
#                      gel and the pad, dimensionless
#   texture            surface relief seen by the gel: kind (smooth, layer_lines, bumps, knurl,
#                      dimples, reticulate, pits, pores, ridges, achenes), pitch_mm (spacing of
#                      the features), depth_mm (their height, > 0 raised, < 0 recessed),
#                      feature_mm (a feature's diameter or a ridge's width)
#   grain_adhesion     0..1: how readily rice grains stay stuck between the gel and this surface
#                      (share of the trap area they fill at the grasp, and the share of grains
#                      a rub stroke cannot dislodge), dimensionless; rough, porous or fuzzy
#                      surfaces hold more (an estimate from the surface, not a measurement)
#   burial_depth_mm    depth of the object's centre below the rice surface, mm: 12 mm for all
#                      that fit (the top at least 2 mm under the surface for the small ones;
#                      a fixed insert depth of ~12 mm then puts the centre between the gel's
#                      rows), or resting on the bin floor where the 30 mm of rice is too
#                      shallow (golf ball: 30 - 20.5 = 9.5 mm)
#
# Gel friction: silicone elastomer against hard plastics and shells is typically 0.6-1.0
# (dry, clean); foams and rubbery paints grip more. Stiffness: a rigid object (PLA, a golf
# ball) is far stiffer than the gel (15 N/mm) and the pad (25 N/mm), so the grip's stiffness
# is theirs; seeds and shells are a few hundred N/mm; foam a few N/mm.

objects:
  tree_seed_1:                   # a round, ribbed tree seed (Table I "Tree Seed 1")
    shape: ellipsoid             # round seeds are slightly oblate, not spheres
    size_mm: [10.8, 9.8, 9.2]    # mm, length x width x thickness (paper: "around 10 mm")
    irregularity: 0.03           # ribs and a blunt point: ~0.3 mm off an ellipsoid, dimensionless
    mass_g: 0.45                 # g: woody seed, ~0.9 g/cm^3 x 0.51 cm^3
    stiffness_n_per_mm: 400.0    # N/mm: hard seed coat (a few um per N; far stiffer than the gel)
    friction: 0.7                # on silicone at 1 N, dry seed coat (typical 0.6-0.8)
    texture: {kind: ridges, pitch_mm: 1.6, depth_mm: 0.12, feature_mm: 0.5}  # mm: longitudinal ribs
    grain_adhesion: 0.35         # 0..1: ribs hold grains in their furrows (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre), top ~7 mm under it
  tree_seed_2:                   # a smooth, glossy tree seed (Table I "Tree Seed 2")
    shape: ellipsoid             # slightly flattened on its hilum side
    size_mm: [10.2, 9.6, 8.6]    # mm, length x width x thickness (paper: "around 10 mm")
    irregularity: 0.03           # the flattened hilum side: ~0.3 mm off an ellipsoid, dimensionless
    mass_g: 0.5                  # g: ~1.1 g/cm^3 x 0.44 cm^3
    stiffness_n_per_mm: 500.0    # N/mm: hard, glossy coat
    friction: 0.6                # on silicone at 1 N: glossy coat grips a little less
    texture: {kind: pits, pitch_mm: 2.5, depth_mm: -0.05, feature_mm: 0.6}  # mm: sparse shallow marks
    grain_adhesion: 0.2          # 0..1: a smooth coat sheds grains (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  almond:                        # an almond kernel (Prunus dulcis): elliptical and flat
    shape: ellipsoid             # flat teardrop approximated by an ellipsoid
    size_mm: [23.0, 13.0, 8.5]   # mm: typical kernel length x width x thickness
    irregularity: 0.06           # teardrop, pointed at one end: ~0.6 mm off an ellipsoid
    mass_g: 1.2                  # g: typical kernels weigh 1.0-1.4 g
    stiffness_n_per_mm: 150.0    # N/mm: firm kernel (cracks at ~100-200 N)
    friction: 0.6                # on silicone at 1 N: dry, papery skin
    texture: {kind: pits, pitch_mm: 1.0, depth_mm: -0.08, feature_mm: 0.5}  # mm: pitted skin
    grain_adhesion: 0.4          # 0..1: the pitted skin holds rice dust (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  peanut:                        # an in-shell peanut (Arachis hypogaea), two-kernel pod
    shape: ellipsoid             # elongated pod approximated by an ellipsoid ...
    size_mm: [28.0, 13.0, 12.0]  # mm: typical pod length x width x thickness
    irregularity: 0.10           # ... with a waist between the kernels: ~1.3 mm off it across 13 mm
    mass_g: 1.6                  # g: typical pods weigh 1.3-2.0 g
    stiffness_n_per_mm: 80.0     # N/mm: thin, crushable shell
    friction: 0.8                # on silicone at 1 N: fibrous shell
    texture: {kind: reticulate, pitch_mm: 2.5, depth_mm: 0.2, feature_mm: 0.5}  # mm: netted shell
    grain_adhesion: 0.5          # 0..1: the net traps grains (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  soft_ball:                     # a deformable foam sphere (PU foam ball; size not in the paper)
    shape: sphere                # moulded ball
    size_mm: [25.0, 25.0, 25.0]  # mm: a 25 mm foam ball
    mass_g: 1.2                  # g: PU foam ~150 kg/m^3 x 8.2 cm^3
    stiffness_n_per_mm: 1.5      # N/mm: ~1.5 N per mm of squeeze (soft foam ball)
    friction: 1.0                # on silicone at 1 N: foam skin grips
    texture: {kind: pores, pitch_mm: 0.5, depth_mm: -0.06, feature_mm: 0.3}  # mm: open cells
    grain_adhesion: 0.5          # 0..1: a porous skin holds grains (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  pla_ball_1:                    # 3D-printed PLA ball, fine layers (sizes of the three not in the paper)
    shape: sphere                # printed sphere
    size_mm: [20.0, 20.0, 20.0]  # mm: the smallest of 20/25/30 mm
    mass_g: 2.1                  # g: PLA 1.24 g/cm^3 x 4.19 cm^3 x ~40 % (walls + infill)
    stiffness_n_per_mm: 2000.0   # N/mm: rigid next to the gel (15 N/mm) and pad (25 N/mm)
    friction: 0.6                # on silicone at 1 N: PLA
    texture: {kind: layer_lines, pitch_mm: 0.3, depth_mm: 0.04, feature_mm: 0.3}  # mm: 0.3 mm FDM layers
    grain_adhesion: 0.15         # 0..1: smooth plastic sheds grains (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  pla_ball_2:                    # 3D-printed PLA ball with a bumped surface
    shape: sphere                # printed sphere
    size_mm: [25.0, 25.0, 25.0]  # mm: the middle of 20/25/30 mm
    mass_g: 4.1                  # g: 1.24 g/cm^3 x 8.18 cm^3 x ~40 %
    stiffness_n_per_mm: 2000.0   # N/mm: rigid
    friction: 0.6                # on silicone at 1 N: PLA
    texture: {kind: bumps, pitch_mm: 2.4, depth_mm: 0.3, feature_mm: 1.4}  # mm: printed bumps
    grain_adhesion: 0.3          # 0..1: grains lodge between the bumps (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  pla_ball_3:                    # 3D-printed PLA ball with a knurled surface
    shape: sphere                # printed sphere
    size_mm: [30.0, 30.0, 30.0]  # mm: the largest of 20/25/30 mm
    mass_g: 6.1                  # g: 1.24 g/cm^3 x 14.1 cm^3 x ~35 %
    stiffness_n_per_mm: 2000.0   # N/mm: rigid
    friction: 0.6                # on silicone at 1 N: PLA
    texture: {kind: knurl, pitch_mm: 1.8, depth_mm: 0.25, feature_mm: 0.5}  # mm: crossed grooves
    grain_adhesion: 0.3          # 0..1: grooves hold grains (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre)
  strawberry:                    # an artificial strawberry: irregular, cone-like, seeded skin
    shape: ellipsoid             # cone-like body approximated by an ellipsoid ...
    size_mm: [35.0, 30.0, 27.0]  # mm: a medium strawberry
    irregularity: 0.12           # ... with lobes: +-12 % width change with rotation
    mass_g: 4.0                  # g: foam-filled plastic, ~0.27 g/cm^3 x 14.8 cm^3
    stiffness_n_per_mm: 6.0      # N/mm: soft painted foam body
    friction: 0.9                # on silicone at 1 N: rubbery paint
    texture: {kind: achenes, pitch_mm: 3.5, depth_mm: 0.25, feature_mm: 1.0}  # mm: the "seeds"
    grain_adhesion: 0.45         # 0..1: grains lodge around the seeds (estimate)
    burial_depth_mm: 12.0        # mm below the rice surface (centre), top ~1.5 mm under it
  golf_ball:                     # a golf ball, dimpled
    shape: sphere                # regulation ball
    size_mm: [41.0, 41.0, 41.0]  # mm: paper, 41 mm (regulation 42.67 mm)
    mass_g: 45.9                 # g: regulation maximum 45.93 g (USGA/R&A rules)
    stiffness_n_per_mm: 350.0    # N/mm: compression ~90, i.e. ~2.5 mm under ~900 N
    friction: 0.6                # on silicone at 1 N: ionomer cover
    texture: {kind: dimples, pitch_mm: 3.9, depth_mm: -0.25, feature_mm: 3.6}  # mm: ~350 dimples
    grain_adhesion: 0.35         # 0..1: grains sit in the dimples (estimate)
    burial_depth_mm: 9.5         # mm: rests on the bin floor (centre 20.5 mm above it, 30 mm of rice)

# The object buried in the bin when a run does not choose one (--object NAME; none = empty bin).
# It lives here, next to the catalogue, so a config without the catalogue has no object.
sim:
  object: pla_ball_1
