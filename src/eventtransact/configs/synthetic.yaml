# The embedded default: synthetic DVS gestures from the simulator, a small VTN (timm resnet10t spatial encoder).
# `make demo` trains it on the CPU and tests the best checkpoint.
seed_everything: 0
trainer:
  max_epochs: 12
  accelerator: cpu
  devices: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: synthetic
model:
  alpha: 1.0
  tau: 0.1
  loss_variant: paper
  warmup_epochs: 1
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-3
      weight_decay: 0.05
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: resnet10t
      temporal_depth: 3
      temporal_heads: 8
      attention_window: 8
data:
  class_path: eventtransact.data.SyntheticGesturesDataModule
  init_args:
    root: .cache/synthetic
    sensor_size: [64, 64]
    train_per_class: 30
    val_per_class: 6
    test_per_class: 15
    batch_size: 8
    num_workers: 1
    frames:
      n_frames: 8
      spacing_us: 100000
      rho_us: 100000
      img_size: 32
      in_chans: 2
      normalize: log1p
