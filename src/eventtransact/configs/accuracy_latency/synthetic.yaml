# The accuracy-vs-latency benchmark on the synthetic gestures (benchmarks/accuracy_latency.py): one
# budget and recipe for every model (cross-entropy, AdamW, 12 epochs, 8 frames of 32x32); the model comes
# from a second config, e.g.
#   eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/r3d_18.yaml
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
      name: accuracy_latency_synthetic
model:
  alpha: 0.0  # the same loss for every model: the baselines have no per-frame embeddings for L_EC
  warmup_epochs: 1
  label_smoothing: 0.1
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-3
      weight_decay: 0.05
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
