# The card insertion without insert_card's sideways correction (max_shift_mm 0): the card goes
# straight down where the exploration left it. The ablation that shows whether the correction,
# an addition to the paper, earns its place.
name: card_insertion_no_side
description: Card insertion without the sideways correction over the slot (ablation).
root:
  subtree:
    use: card_insertion.yaml
    with: {max_shift_mm: 0}
