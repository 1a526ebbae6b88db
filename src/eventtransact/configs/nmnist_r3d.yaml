# A 3D CNN on N-MNIST: R3D-18 (torchvision, random weights, 2-channel stem) on the clips of configs/nmnist.yaml
# (4 frames of 100 ms at 34x34, random shifts, label smoothing, the final epoch kept), added after it, at the schedule
# it was measured with: 50 epochs, a tenth of each digit held out for a validation curve (configs/nmnist.yaml's
# 100 epochs on every recording would take R3D-18 past 15 minutes on a 2-core CPU):
#   eventtransact fit --config configs/nmnist.yaml --config configs/nmnist_r3d.yaml --data.root /data/N-MNIST
# It convolves over time as well as space; on N-MNIST it scores above the VTN of configs/nmnist.yaml at several
# times its fit time (README, "Accuracy on real recordings"). Fitted with bf16 autocast (the CPU's bf16 matrix
# units; on a CPU without them set --trainer.precision=32-true, slower) and torch's fused AdamW (the same update in
# one kernel; step by step AdamW is a sizeable share of each training step for 33 M parameters on a CPU; Lightning
# refuses gradient clipping, --trainer.gradient_clip_val, with a fused optimizer under bf16-mixed). It has
# no per-frame embeddings, so L_EC is off (alpha: 0) and `stream` recomputes each clip (it says so).
trainer:
  precision: bf16-mixed
  max_epochs: 50
  limit_val_batches: 1.0
model:
  alpha: 0.0
  optimizer:
    init_args:
      fused: true  # torch's one-kernel AdamW: the same update, far less time a step on R3D-18's 33 M parameters
  model:
    class_path: eventtransact.models.VideoClassifier
    init_args:
      arch: r3d_18
data:
  init_args:
    val_fraction: 0.1
