# The singulation tree with the grip fixed at p_stable during the rub (no MPC regulation while
# rubbing): the ablation that shows why the paper keeps the tactile MPC running.
name: singulation_no_hold
description: Singulation with a fixed grip during the rub (ablation).
root:
  subtree:
    use: singulation.yaml
    with: {hold_during_rub: false}
