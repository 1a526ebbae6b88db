# DVS128 Gesture, 10-class protocol ("other gestures" removed from train and test;
# the paper reports 97.69 %).
# The paper's setup: VTN with a ViT-B/16 spatial encoder at 224x224, clips of n = 16 frames, 3-layer / 8-head
# Longformer temporal encoder, L = L_C + 1.0 * L_EC (tau 0.1), 100 epochs of Adam (lr 4e-5, betas 0.9/0.999,
# eps 1e-8), 10 warm-up epochs then cosine, 5 uniformly spaced test clips. Subjects 1-23 train, 24-29 test;
# subjects 21-23 are held out for validation (val_subjects: [] trains on all 23 as the paper, validating on
# the training recordings).
# Data: either tonic's DVSGesture layout (ibmGestureTrain/, ibmGestureTest/) or the IBM release
# (DvsGesture/userNN_<lighting>.aedat + _labels.csv); see eventtransact.data.dvs_gesture.
#   eventtransact cache --config configs/dvs_gesture_10.yaml --data.root PATH   # decode once
#   eventtransact fit --config configs/dvs_gesture_10.yaml --data.root PATH
# The authors' released code differed (README, "Choices, and where the authors' released code differs"): rho = 5 ms count frames every 25 ms
# (frames.rho_us: 5000, frames.normalize: none), training on the first 500 ms of each gesture
# (data.train_first_ms: 500), SimCLR-style loss (model.loss_variant: released).
seed_everything: 0
trainer:
  max_epochs: 100
  accelerator: auto
  devices: 1
  # precision: bf16-mixed  # faster on GPUs with bf16; the paper does not say
  log_every_n_steps: 20
  callbacks:
    - class_path: eventtransact.training.PretrainedReport  # writes pretrained_report.json to the run folder
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: dvs_gesture_10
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
      # ImageNet-pretrained ViT-B/16 as in the paper: timm's vit_base_patch16_224.augreg2_in21k_ft_in1k, downloaded
      # on first use (~350 MB) into the Hugging Face cache (HF_HOME, default ~/.cache/huggingface); offline, the
      # error names the file to place. Or pretrained: false with a local file as pretrained_path; false and null
      # train from scratch.
      pretrained: true
      pretrained_path: null
data:
  class_path: eventtransact.data.DVSGestureDataModule
  init_args:
    root: data/DVSGesture
    num_classes: 10
    layout: auto
    val_subjects: [21, 22, 23]
    train_first_ms: null
    cache_dir: auto
    batch_size: 8
    num_workers: 4
    test_clips: 5
    frames:
      n_frames: 16
      spacing_us: 25000
      rho_us: 25000
      img_size: 224
      in_chans: 2
      normalize: log1p
