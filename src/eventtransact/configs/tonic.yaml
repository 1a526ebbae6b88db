# Any tonic data set (https://tonic.readthedocs.io) as the data module: edit `dataset` to the tonic class, `save_to`
# to the folder that holds tonic's <ClassName>/ folder (as tonic.datasets.<ClassName>(save_to=...) made it), and the
# class's other arguments in `dataset_args`. Nothing is downloaded at run time: fetch the data set once with tonic.
#   eventtransact fit --config configs/tonic.yaml --data.init_args.save_to /data/tonic
# Here N-Caltech101 (101 object classes and a background class, ATIS recordings of different sizes): it has no
# train/test split, so the module splits it by class (val_fraction, test_fraction, seeded by split_seed); with a class
# that has a `train` argument (tonic.datasets.NMNIST, DVSGesture, POKERDVS, ...) the test split is train=False and
# validation is held out of train=True. sensor_size: null takes the class's (N-Caltech101 states none: the largest
# extent of its recordings, found once at setup; give [W, H] to skip that pass). Class names come from the class
# (N-Caltech101: its folder names).
seed_everything: 0
trainer:
  max_epochs: 50
  accelerator: auto
  devices: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: tonic
model:
  alpha: 0.0
  tau: 0.1
  loss_variant: paper
  warmup_epochs: 2
  label_smoothing: 0.1
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-3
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
  class_path: eventtransact.data.TonicDataModule
  init_args:
    dataset: tonic.datasets.NCALTECH101
    save_to: data/tonic
    dataset_args: {}  # the class's other arguments, e.g. {first_saccade_only: true} for tonic.datasets.NMNIST
    sensor_size: null
    val_fraction: 0.1
    test_fraction: 0.2
    split_seed: 0
    batch_size: 16
    num_workers: 1
    spatial:
      translate: 0.05
    frames:
      n_frames: 4
      spacing_us: 75000
      rho_us: 100000
      img_size: 64
      in_chans: 2
      normalize: log1p
