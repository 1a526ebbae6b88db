# The accuracy-vs-latency benchmark on N-MNIST (benchmarks/accuracy_latency.py): one budget and recipe for
# every model (cross-entropy, AdamW, 15 epochs, 8 frames of 50 ms every 37.5 ms, resized to 32x32,
# shifts of up to 3 pixels); the model comes from a second config, e.g.
#   eventtransact fit --config configs/accuracy_latency/nmnist.yaml --config configs/accuracy_latency/models/r3d_18.yaml \
#     --data.root /data/N-MNIST
# (8 frames rather than configs/nmnist.yaml's 4: S3D needs at least 6.) Trained under bf16 autocast
# (precision: bf16-mixed), much faster for the 3D CNNs on a CPU with bf16 matrix units (AMX or AVX-512 BF16;
# this machine has AMX); on a CPU without them set --trainer.precision=32-true. Latency is timed in float32.
seed_everything: 0
trainer:
  max_epochs: 15
  accelerator: cpu
  devices: 1
  precision: bf16-mixed
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: accuracy_latency_nmnist
model:
  alpha: 0.0
  warmup_epochs: 1
  label_smoothing: 0.1
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-3
      weight_decay: 0.05
data:
  class_path: eventtransact.data.NMNISTDataModule
  init_args:
    root: data/N-MNIST
    val_fraction: 0.1
    batch_size: 32
    num_workers: 1
    spatial:
      translate: 0.09
    frames:
      n_frames: 8
      spacing_us: 37500
      rho_us: 50000
      img_size: 32  # resized from the 34x34 sensor, so that 4-pixel ViT patches tile it
      in_chans: 2
      normalize: log1p
