# Ablation override: no event-contrastive loss (the paper's "without L_EC", 95.49 % reported on DVS 11).
# alpha = 0 also turns off the twin view (the data module does not compute it).
#   eventtransact fit --config configs/vtn_vit_b.yaml --config configs/no_lec.yaml
model:
  alpha: 0.0
trainer:
  logger:
    init_args:
      name: no_lec
