# The card insertion without the flip: the card goes on with whatever face the scoop turned to
# the sensor; when that is the back, the exploration finds no digits to follow. The ablation
# that shows what the flip is for.
name: card_insertion_no_flip
description: Card insertion without turning the card over (ablation).
root:
  subtree:
    use: card_insertion.yaml
    with: {flip: false}
