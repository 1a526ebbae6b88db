# N-EPIC Kitchens, protocol D1->D2: train on D1 (P08) train, test on the D2 test split (unseen kitchen D2;
# the paper reports 42.43 %).
# The paper's setup: VTN with a ViT-B/16 spatial encoder at 224x224, clips of n = 16 frames, 3-layer / 8-head
# Longformer temporal encoder, L = L_C + 1.0 * L_EC (tau 0.1), 100 epochs of Adam (lr 4e-5, betas 0.9/0.999,
# eps 1e-8), 10 warm-up epochs then cosine, 5 uniformly spaced test clips.
# Data: root/voxels_xy_3/<video_id>/event_<index:010d>.npy and the MM-SADA split pickles (D1_train.pkl ...) in
# root (or data.annotations). A frame is the sum of rho_voxels voxel grids, frames spacing_voxels apart; the
# 3 voxel bins are the 3 input channels. 10 % of D1's training videos are held out for validation.
#   eventtransact fit --config configs/nepic_d1_d2.yaml --data.root PATH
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
      name: nepic_d1_d2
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
  class_path: eventtransact.data.NEPICKitchensDataModule
  init_args:
    root: data/N-EPIC-Kitchens
    protocol: "D1->D2"
    annotations: null
    rgb_frames_per_voxel: 6
    spacing_voxels: 1
    rho_voxels: 1
    val_fraction: 0.1
    batch_size: 8
    num_workers: 4
    test_clips: 5
    frames:
      n_frames: 16
      img_size: 224
      in_chans: 3
      normalize: log1p
