# The VTN with timm's resnet18 as its spatial encoder, its frame embeddings standardised before the temporal encoder
# (frame_norm: batch) and the temporal position table started on their scale (temporal_pos_std: 1.0), so that the
# temporal encoder can read the frames' order; add after a data set's config, e.g.
#   eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/vtn_resnet18_fn_pos.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: resnet18
      frame_norm: batch
      temporal_pos_std: 1.0
