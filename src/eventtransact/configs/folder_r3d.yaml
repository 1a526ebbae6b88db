# A 3D CNN on your own recordings: R3D-18 (torchvision, random weights, 2-channel stem) on 8 frames of 32x32,
# added after configs/folder.yaml (same data, sampling, augmentation and schedule):
#   eventtransact fit --config configs/folder.yaml --config configs/folder_r3d.yaml --data.root PATH
# It convolves over time and keeps where motion happens, which the VTN's pooled frame embeddings do not; on the
# 8 DVS128 recordings it was measured by leave-one-recording-out against configs/folder.yaml (README, "The two
# walking folds"). It has no per-frame embeddings, so L_EC is off (alpha: 0) and `stream` recomputes each clip
# (it says so).
model:
  alpha: 0.0
  model:
    class_path: eventtransact.models.VideoClassifier
    init_args:
      arch: r3d_18
data:
  init_args:
    frames:
      img_size: 32
