# The VTN with timm's resnet18 as its spatial encoder and its frame embeddings standardised before the temporal
# encoder (frame_norm: batch, a BatchNorm over the batch's frames); add after a data set's config, e.g.
#   eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/vtn_resnet18_fn.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: resnet18
      frame_norm: batch
