# Ablation override: no event-specific augmentation of the twin view (the paper's "without event
# augmentations", 92.71 % reported on DVS 11): same window rho and no event drop, so L_EC sees two
# identical views.
#   eventtransact fit --config configs/vtn_vit_b.yaml --config configs/no_event_aug.yaml
data:
  init_args:
    twin:
      rho_prob: 0.0
      drop_prob: 0.0
      time_drop_prob: 0.0
      area_drop_prob: 0.0
trainer:
  logger:
    init_args:
      name: no_event_aug
