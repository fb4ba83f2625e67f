# The card insertion without tactile exploration: the card is rotated and inserted where the scoop
# left it in the grasp (the nominal pose). The ablation that shows what the exploration is for.
name: card_insertion_no_explore
description: Card insertion at the nominal grasp, without tactile exploration (ablation).
root:
  subtree:
    use: card_insertion.yaml
    with: {explore: false}
