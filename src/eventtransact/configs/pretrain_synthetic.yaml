# The VTN of configs/folder.yaml (the event_cnn_s encoder at 64x64, 2 temporal blocks of 4 heads) trained on the
# embedded synthetic gestures, added after configs/synthetic.yaml (its data kept; cross-entropy alone, as in
# configs/folder.yaml, with label smoothing, for 30 epochs):
#   eventtransact fit --config configs/synthetic.yaml --config configs/pretrain_synthetic.yaml
# A starting point for a fit on a handful of your own recordings, in place of random weights: everything but the
# classifier (the encoder, the temporal part, the head's hidden layer) is carried over:
#   eventtransact fit --config configs/folder.yaml --data.root PATH \
#       --model.init_from=runs/pretrain_synthetic/version_0/checkpoints/last.ckpt
# Nothing is downloaded: the gestures are simulated on first use.
trainer:
  max_epochs: 30
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: pretrain_synthetic
model:
  alpha: 0.0
  label_smoothing: 0.1
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: event_cnn_s
      temporal_depth: 2
      temporal_heads: 4
      attention_window: null
      head_hidden: 256
data:
  init_args:
    frames:
      img_size: 64
