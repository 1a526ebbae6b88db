# R(2+1)D-18 (torchvision, random weights, 2-channel stem) as the model: add after a data set's config, e.g.
#   eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/r2plus1d_18.yaml
# It has no per-frame embeddings, so L_EC is off (alpha: 0).
model:
  alpha: 0.0
  model:
    class_path: eventtransact.models.VideoClassifier
    init_args:
      arch: r2plus1d_18
