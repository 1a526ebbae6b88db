# N-MNIST (ATIS 34x34, 10 digits) on a CPU: a VTN whose spatial encoder is a small VGG-style CNN at the
# sensor's own 34x34 (timm's ImageNet stems shrink such frames to a few pixels), 4 frames of 100 ms every
# 75 ms over the ~300 ms recording, random shifts of up to 3 pixels, label smoothing, 100 epochs on every
# Train recording. The final epoch is kept (checkpoint.monitor: null, so best.ckpt is last.ckpt): validation
# accuracy swings from epoch to epoch until the learning rate has decayed, and the epoch chosen on a small
# validation split is often a lucky spike (benchmarks/results/nmnist_dev.md). So no recording is held out for
# validation; for a validation curve to watch, hold out a tenth of each digit:
#   --data.init_args.val_fraction=0.1 --trainer.limit_val_batches=1.0
# (100 epochs on every recording against the earlier 50 with a validation tenth: chosen on the development
# split, benchmarks/results/nmnist_dev_long_all.md; that recipe is `git show 11d8ead:configs/nmnist.yaml`.)
# Cross-entropy only: in this project's measurements L_EC did not help here (see the README); turn it on
# with --model.alpha=1 (Eq. 2) or --model.alpha=1 --model.loss_variant=released (NT-Xent).
# The more accurate N-MNIST recipe adds configs/nmnist_r3d.yaml (R3D-18 in place of the VTN, on this file's clips
# at the earlier schedule; chosen on the development split, see the README):
#   eventtransact fit --config configs/nmnist.yaml --config configs/nmnist_r3d.yaml --data.root /data/N-MNIST
# Expects the official layout root/Train/<digit>/<id>.bin (and root/Test/...):
#   eventtransact fit --config configs/nmnist.yaml --data.root /data/N-MNIST
seed_everything: 0
trainer:
  max_epochs: 100
  limit_val_batches: 0  # no validation split (below)
  accelerator: cpu
  devices: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: nmnist
checkpoint:
  monitor: null  # keep the final epoch (best.ckpt = last.ckpt)
model:
  alpha: 0.0
  tau: 0.1
  loss_variant: paper
  warmup_epochs: 2
  label_smoothing: 0.1
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 2.0e-3
      weight_decay: 0.05
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: event_cnn_s
      temporal_depth: 2
      temporal_heads: 4
      attention_window: null
      head_hidden: 256
data:
  class_path: eventtransact.data.NMNISTDataModule
  init_args:
    root: data/N-MNIST
    # every Train recording trains (no checkpoint is chosen on a validation split; 0.1: a curve to watch)
    val_fraction: 0.0
    batch_size: 32
    num_workers: 1
    spatial:
      translate: 0.09  # up to 3 of 34 pixels; whole-pixel shifts, so frames stay exact counts
    frames:
      n_frames: 4
      spacing_us: 75000
      rho_us: 100000
      img_size: 34
      in_chans: 2
      normalize: log1p
