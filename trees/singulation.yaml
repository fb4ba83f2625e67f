# Singulation (paper, section IV-A and V-A): retrieve an object buried in rice by touch alone,
# rub the rice grains off it between the fingertips while the tactile MPC keeps the grip, then
# classify it from the GelSight image and drop it off by class.
#
#   approach -> reference -> insert into the rice -> MPC grasp -> lift (MPC holding)
#   -> rub (MPC holding) -> classify -> place (MPC holding) -> release -> home
name: singulation
description: Retrieve, singulate and classify one object buried in rice.
rate_hz: 60

params:
  depth_mm: 12                # fingertip depth below the rice surface: level with the object's centre
  open_mm: 50                 # WSG opening for the insertion, wide enough for a golf ball
  c_desired: $config.mpc.c_desired_px   # contact-area setpoint of the MPC, px (Table II)
  rub_cycles: 3               # back-and-forth rubs of the linear actuators
  rub_speed_mm_s: 4           # actuator speed of the rub: slow enough that the MPC (10 mm/s, 30 mm/s^2,
                              #   ~80 ms from frame to finger) follows a rolling nut's changing width
  hold_during_rub: true       # keep the MPC regulating the grip while rubbing (the paper's method)
  lift_mm: 60                 # out of the rice
  place_a_labels: [pla_ball_1, pla_ball_2, pla_ball_3, golf_ball, soft_ball]  # the rest go to place_b

blackboard:
  task.hold_during_rub: $params.hold_during_rub

subtrees:
  approach:
    description: Over the bin with the fingers straight and the gripper open; a no-contact reference.
    params: {open_mm: 50}
    root:
      sequence:
        name: approach
        children:
          - skill: move_to
            with: {pose: above_bin, speed_mm_s: 150}
          - skill: set_fingers
            with: {left_mm: 0, right_mm: 0, left_deg: 0, right_deg: 0}
          - skill: open_gripper
            with: {width_mm: $params.open_mm, speed_mm_s: 100}
          - skill: capture_reference
            with: {frames: 10}

  grasp:
    description: Into the rice, then close with the tactile MPC until the contact area holds.
    params: {depth_mm: 20, c_desired: $config.mpc.c_desired_px}
    root:
      sequence:
        name: grasp
        children:
          - skill: insert_into_media
            with: {depth_mm: $params.depth_mm, speed_mm_s: 10}
          - timeout:
              seconds: 15
              child:
                skill: mpc_grasp
                with: {c_desired: $params.c_desired}

  rub:
    description: Strip the grains off; with the MPC holding the grip unless the tree says not to.
    params: {cycles: 3, speed_mm_s: 4, c_desired: $config.mpc.c_desired_px}
    root:
      selector:
        name: rub
        children:
          - sequence:
              name: rub_holding
              children:
                - check: {key: task.hold_during_rub, equals: true}
                - parallel:
                    name: rub_with_mpc
                    success: one
                    children:
                      - skill: mpc_grasp
                        name: hold_grip
                        with: {c_desired: $params.c_desired, hold: true}
                      - skill: rub
                        with: {cycles: $params.cycles, speed_mm_s: $params.speed_mm_s}
          - sequence:
              name: rub_fixed_grip
              children:
                - check: {key: task.hold_during_rub, equals: false}
                - skill: rub
                  with: {cycles: $params.cycles, speed_mm_s: $params.speed_mm_s}

  place:
    description: Drop the object off by its class.
    params: {place_a_labels: []}
    root:
      sequence:
        name: place
        children:
          - selector:
              name: sort
              children:
                - sequence:
                    name: to_place_a
                    children:
                      - check: {key: classification.label, in: $params.place_a_labels}
                      - skill: move_to
                        with: {pose: place_a, speed_mm_s: 100}
                - skill: move_to
                  name: to_place_b
                  with: {pose: place_b, speed_mm_s: 100}
          - skill: release
            with: {width_mm: 50}

root:
  sequence:
    name: singulate
    children:
      - skill: home
        name: home
      - subtree: {use: approach, with: {open_mm: $params.open_mm}}
      - subtree: {use: grasp, with: {depth_mm: $params.depth_mm, c_desired: $params.c_desired}}
      - parallel:
          name: lift_holding
          success: one
          children:
            - skill: mpc_grasp
              name: hold_grip
              with: {c_desired: $params.c_desired, hold: true}
            - skill: lift
              with: {height_mm: $params.lift_mm, speed_mm_s: 30}
      - subtree:
          use: rub
          with: {cycles: $params.rub_cycles, speed_mm_s: $params.rub_speed_mm_s, c_desired: $params.c_desired}
      - skill: classify
      - set: {key: result.label, value: "{classification.label}"}
      - subtree: {use: place, with: {place_a_labels: $params.place_a_labels}}
      - skill: home
        name: back_home
