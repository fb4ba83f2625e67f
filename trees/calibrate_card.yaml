# The GelSight's mounting offset and true mm per pixel, measured on the cell (issue 23): the gel
# presses a corner of the card reader (whose pose is taught) twice, 6 mm apart along the tool's
# x and up; calibrate_gel writes card.calibration, which explore_push and insert_card use to
# turn their image targets into the same places on the tool. Run alone, or as the first
# subtree of card_insertion.yaml.
name: calibrate_card
description: Measure the gel's mounting offset and mm per pixel on a corner of the card reader.
rate_hz: 60

root:
  sequence:
    name: calibrate_card
    children:
      - skill: move_to
        with: {pose: reader_corner_above, speed_mm_s: 150}
      - skill: open_gripper
        with: {width_mm: 64, speed_mm_s: 100}
      - skill: capture_reference
        with: {frames: 10}
      - skill: move_to
        name: down_beside_the_reader
        with: {pose: reader_corner, speed_mm_s: 80}
      - skill: calibrate_gel
        with: {corner_mm: [-7.0, -25.0], step_mm: [-6.0, 6.0]}
      - skill: open_gripper
        with: {width_mm: 64, speed_mm_s: 100}
      - skill: move_to
        name: up_from_the_reader
        with: {pose: reader_corner_above, speed_mm_s: 80}
