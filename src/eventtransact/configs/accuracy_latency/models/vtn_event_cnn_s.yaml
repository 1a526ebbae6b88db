# The VTN of configs/nmnist.yaml: the small event CNN (event_cnn_s) as its spatial encoder and a 2-layer temporal
# encoder with full attention; add after a data set's config, e.g.
#   eventtransact fit --config configs/accuracy_latency/nmnist.yaml --config configs/accuracy_latency/models/vtn_event_cnn_s.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: event_cnn_s
      temporal_depth: 2
      temporal_heads: 4
      attention_window: null
      head_hidden: 256
