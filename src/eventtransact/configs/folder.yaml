# Your own recordings, one folder per class: root/<class_name>/<recording>, in any format read_events reads
# (the class names are the folder names, in sorted order). The root is required:
#   eventtransact fit --config folder --data.root PATH
#   eventtransact test --config folder --ckpt_path RUN/checkpoints/last.ckpt --data.root NEW_FOLDER
#                                                            # a trained model on new recordings (all of them)
#   python benchmarks/ablation.py --config configs/folder.yaml --folds K --checkpoint last \
#       -- --data.init_args.root=PATH                          # k-fold cross-validation by recording
# Classes in the file names instead (e.g. the 8 DVS128 recordings named ..._walking_..., ..._standing_up_...,
# ..._right_clamp_...): --data.class_from=filename --data.classes=[walking,standing_up,clamp] (each class
# name is searched in the file names; class_patterns: {class: regex} for other names).
#
# With a few recordings per class no validation split can hold every class and leave enough to train on:
# this config trains on every recording for a fixed number of epochs, skips validation and keeps the final
# epoch (last.ckpt; best.ckpt is the same epoch). Choose the epochs and judge the recipe by cross-validation
# (every recording tested once by a model that never saw it), not on a validation split. With no test split
# either, `test` on this config tests every recording under --data.root.
seed_everything: 0
trainer:
  max_epochs: 20
  limit_val_batches: 0
  accelerator: cpu
  devices: 1
  log_every_n_steps: 5
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: folder
checkpoint:
  monitor: null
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
  class_path: eventtransact.data.EventFolderDataModule
  init_args:
    # root/<class_name>/<recording>; `filename`: classes searched in the file names (see above)
    class_from: folder
    # label order (default: the sorted class folder names); a trained model's test folder is mapped to the
    # checkpoint's names
    classes: null
    # train on every recording (see above); fractions > 0 split by recording, stratified by class
    val_fraction: 0.0
    test_fraction: 0.0
    split_seed: 0
    # each recording cut into 2 s samples every 1 s; test figures are given per window and per recording
    sample_length_ms: 2000
    sample_stride_ms: 1000
    # "auto": the user cache folder ($XDG_CACHE_HOME/eventtransact or ~/.cache/eventtransact), never inside root;
    # a path: that folder; null: no cache
    cache_dir: auto
    # each class equally often per epoch (long recordings of one class would otherwise dominate)
    balanced: true
    batch_size: 16
    num_workers: 1
    test_clips: 3
    # zoom, shift and rotation moved onto the events before binning (no flip: it can change a class)
    spatial:
      scale: [0.5, 1.0]
      translate: 0.15
      rotate: 10
      domain: events
    frames:
      n_frames: 8
      spacing_us: 200000
      rho_us: 100000
      img_size: 64
      in_chans: 2
      normalize: log1p
