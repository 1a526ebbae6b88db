# Your own recordings: one folder per class (or classes by file name), in any format read_events reads.
# A working starting point on ../shared/data/dvs128_human_actions (8 DVS128 AEDAT 2.0 recordings, classes by
# file name), cut into 2 s samples every 1 s; the split is made by recording, never by window.
#   eventtransact cache --config configs/folder.yaml          # decode once into the event cache
#   eventtransact fit --config configs/folder.yaml
#   eventtransact test --config configs/folder.yaml --ckpt_path RUN/checkpoints/best.ckpt \
#       --data.root NEW_FOLDER --data.test_all=true           # a trained model on a new folder
# For root/<class_name>/<recording> folders set class_from: folder and drop class_patterns
# (classes default to the sorted folder names).
seed_everything: 0
trainer:
  max_epochs: 10
  accelerator: cpu
  devices: 1
  log_every_n_steps: 5
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: folder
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
      backbone: vit_tiny_patch16_224
      temporal_depth: 3
      temporal_heads: 8
      attention_window: 8
      backbone_kwargs:
        patch_size: 8
data:
  class_path: eventtransact.data.EventFolderDataModule
  init_args:
    root: ../shared/data/dvs128_human_actions
    class_from: filename
    # label order; a trained model's test folder is mapped to these names
    classes: [walking, standing_up, clamp]
    class_patterns:
      walking: walking
      standing_up: standing_up
      clamp: clamp
    # split by recording, per class: with 2 walking, 4 standing-up and 2 clamp recordings the validation split
    # holds one standing-up recording (val_fraction: 0 validates on the training recordings instead)
    val_fraction: 0.25
    test_fraction: 0.25
    split_seed: 0
    sample_length_ms: 2000
    sample_stride_ms: 1000
    # "auto": the user cache folder ($XDG_CACHE_HOME/eventtransact or ~/.cache/eventtransact), never inside root;
    # a path: that folder; null: no cache
    cache_dir: auto
    batch_size: 8
    num_workers: 1
    test_clips: 3
    frames:
      n_frames: 8
      spacing_us: 200000
      rho_us: 100000
      img_size: 64
      in_chans: 2
      normalize: log1p
