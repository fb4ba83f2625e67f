# Card scooping and insertion (paper, section IV-B and V-B): pick a credit card up off the table
# with the fingernail, make sure its embossed digits face the GelSight, find the grasp pose by
# tactile exploration along both edges, and insert the card into the reader.
#
#   calibrate the gel on the reader's corner (calibrate_card.yaml: its mounting offset and
#   mm per pixel, which explore_push and insert_card use)
#   -> approach above_card -> reference -> descend -> scoop (the nail pushes, the card turns up)
#   -> digits toward the sensor? else flip -> explore along x (grasp, read, release, push 8/4/2 mm)
#   -> rotate the card onto its short edge -> explore along y -> over the reader -> insert
#   -> release -> home
name: card_insertion
description: Scoop a card off the table, face its digits to the sensor, find the grasp by touch, insert it.
rate_hz: 60

params:
  nail_mm: 0.5          # the nail's tip over the table while it pushes the card's edge (d in eq. 7), mm
  angle_deg: 20         # the GelSight finger's angle theta during the scoop (eq. 7 to 10), deg
  target_x_px: 195      # where the last digit's edge must lie in the image: the grasp at the card's
                        #   far right end (about 10 mm from it), px
  target_y_px: 184      # where the digits' upper edge must lie after the rotation: the grasp on the
                        #   card's centre line, which the reader's slot needs within +-1 mm, px
  explore: true         # find the grasp by touch (false: insert at the nominal pose)
  flip: true            # turn the card over when its back faces the sensor (false: go on with
                        #   whatever face is there: the ablation card_insertion_no_flip.yaml)
  max_shift_mm: 1.0     # insert_card's sideways correction from the tactile image, at most this
                        #   (0: none; an addition to the paper, see docs/skills.md)
  calibrate: true       # measure the gel's mounting offset and scale first (false: take the
                        #   gel as drawn, at the sensor's nominal mm per pixel)
  max_steps: 14         # pushes allowed per axis

blackboard:
  task.explore: $params.explore
  task.calibrate: $params.calibrate
  task.flip: $params.flip

subtrees:
  pick_up:
    description: Over the card with the gripper open, a no-contact reference, down, and the scoop.
    params: {nail_mm: 0.5, angle_deg: 20}
    root:
      sequence:
        name: pick_up
        children:
          - skill: move_to
            with: {pose: above_card, speed_mm_s: 150}
          - skill: set_fingers
            with: {left_mm: 0, right_mm: 0, left_deg: 0, right_deg: 0}
          - skill: open_gripper
            with: {width_mm: 68, speed_mm_s: 100}
          - skill: capture_reference
            with: {frames: 10}
          - skill: move_relative
            name: descend
            with: {dz_mm: 50, speed_mm_s: 80}
          - skill: scoop
            with: {nail_mm: $params.nail_mm, angle_deg: $params.angle_deg}

  digits_to_sensor:
    description: The digits must face the GelSight; if the back does, turn the card over and look again.
    root:
      selector:
        name: digits_to_sensor
        children:
          - check: {key: card.side, equals: digits}
          - check: {key: task.flip, equals: false}
          - sequence:
              name: turn_over
              children:
                # The wrist flip: the arm turns the wrist 180 deg about the standing card. The
                # paper turns the card over in the hand with the end-effector still; no in-hand
                # flip is modelled yet, so this one stays, named for what it is.
                - skill: flip
                  name: wrist_flip
                - skill: detect_card_side
                - check: {key: card.side, equals: digits}

  find_grasp:
    description: Tactile exploration along the long edge, the rotation, then along the short edge.
    params: {target_x_px: 195, target_y_px: 184, max_steps: 14}
    root:
      sequence:
        name: find_grasp
        children:
          - skill: explore_push
            name: explore_x
            with: {axis: x, target_px: $params.target_x_px, max_steps: $params.max_steps}
          - skill: rotate_card
          - skill: explore_push
            name: explore_y
            with: {axis: y, target_px: $params.target_y_px, max_steps: $params.max_steps}

  insert:
    description: Over the reader, centred on the slot by the tactile estimate (at most 1 mm), down into it, let go, home.
    params: {target_y_px: 184, max_shift_mm: 1.0}
    root:
      sequence:
        name: insert
        children:
          - skill: lift
            with: {height_mm: 80, speed_mm_s: 60}
          - skill: move_to
            with: {pose: card_reader_clear, speed_mm_s: 100}
          - skill: insert_card
            with: {pose: card_reader_clear, depth_mm: 36, aligned_px: $params.target_y_px, edge: left,
                   max_shift_mm: $params.max_shift_mm}
          - skill: release
            with: {width_mm: 20}
          - skill: home
            name: back_home

root:
  sequence:
    name: card_insertion
    children:
      - skill: home
        name: home
      - selector:
          name: calibrate
          children:
            - check: {key: task.calibrate, equals: false}
            - subtree: {use: calibrate_card.yaml}
      - subtree: {use: pick_up, with: {nail_mm: $params.nail_mm, angle_deg: $params.angle_deg}}
      - skill: detect_card_side
      - subtree: digits_to_sensor
      - selector:
          name: grasp_pose
          children:
            - sequence:
                name: by_touch
                children:
                  - check: {key: task.explore, equals: true}
                  - subtree:
                      use: find_grasp
                      with: {target_x_px: $params.target_x_px, target_y_px: $params.target_y_px,
                             max_steps: $params.max_steps}
            - sequence:
                name: nominal
                children:
                  - check: {key: task.explore, equals: false}
                  - skill: rotate_card
      - subtree: {use: insert, with: {target_y_px: $params.target_y_px, max_shift_mm: $params.max_shift_mm}}
