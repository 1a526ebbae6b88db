# The VTN with timm's vit_tiny_patch16_224 as its spatial encoder (random weights unless pretrained: true) and its
# frame embeddings standardised before the temporal encoder (frame_norm: batch): from random weights the ViT gives
# every frame nearly the same embedding, which the temporal encoder cannot read otherwise. Add after a data set's
# config, e.g.
#   eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/vtn_vit_tiny_fn.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: vit_tiny_patch16_224
      backbone_kwargs:
        patch_size: 4  # 8x8 tokens at the 32-pixel frames of these benchmarks (the paper: 16 at 224)
      frame_norm: batch
