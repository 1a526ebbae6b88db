# The paper's full model setting on the embedded synthetic data: ViT-B/16 spatial encoder at 224x224,
# n = 16 frames, 3-layer / 8-head Longformer temporal encoder, L_C + 1.0 * L_EC (tau 0.1), 100 epochs of
# Adam (lr 4e-5, betas 0.9/0.999, eps 1e-8), 10 warm-up epochs then cosine, 5 uniformly spaced test clips.
# On a CPU one clip costs ~2.6 s forward: this is a GPU configuration. For a real data set, combine the
# model section with a data section, e.g. configs/dvs_gesture_11.yaml (which uses the same settings).
#   eventtransact fit --config configs/vtn_vit_b.yaml [--trainer.precision=bf16-mixed]
#   ablations: --config configs/vtn_vit_b.yaml --config configs/no_lec.yaml (or no_event_aug.yaml)
seed_everything: 0
trainer:
  max_epochs: 100
  accelerator: auto
  devices: 1
  log_every_n_steps: 20
  callbacks:
    - class_path: eventtransact.training.PretrainedReport  # writes pretrained_report.json to the run folder
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: vtn_vit_b
model:
  alpha: 1.0
  tau: 0.1
  loss_variant: paper
  warmup_epochs: 10
  optimizer:
    class_path: torch.optim.Adam
    init_args:
      lr: 4.0e-5
      betas: [0.9, 0.999]
      eps: 1.0e-8
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: vit_base_patch16_224
      temporal_depth: 3
      temporal_heads: 8
      proj_dim: 128
      # ImageNet-pretrained ViT-B/16 as in the paper (timm's default weights), downloaded on first use (~350 MB)
      # into the Hugging Face cache (HF_HOME); adapted to 2 channels. Offline, the error names the file to place.
      pretrained: true
      pretrained_path: null  # instead a local ImageNet checkpoint (.pth/.safetensors), with pretrained: false
data:
  class_path: eventtransact.data.SyntheticGesturesDataModule
  init_args:
    root: .cache/synthetic
    sensor_size: [128, 128]
    batch_size: 8
    num_workers: 2
    frames:
      n_frames: 16
      spacing_us: 25000
      rho_us: 25000
      img_size: 224
      in_chans: 2
      normalize: log1p
