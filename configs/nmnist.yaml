# N-MNIST (ATIS 34x34, 10 digits) on this CPU: a small VTN with a timm resnet10t spatial encoder.
# Expects the official layout root/Train/<digit>/<id>.bin (and root/Test/...). The 1000-sample subset in
# ../shared/data/nmnist_small can be laid out that way with
#   python benchmarks/nmnist_ablation.py --make-tree data/N-MNIST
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
      name: nmnist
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
  class_path: eventtransact.data.NMNISTDataModule
  init_args:
    root: data/N-MNIST
    val_fraction: 0.2
    batch_size: 16
    num_workers: 1
    frames:
      n_frames: 8
      spacing_us: 37500
      rho_us: 37500
      img_size: 32
      in_chans: 2
      normalize: log1p
