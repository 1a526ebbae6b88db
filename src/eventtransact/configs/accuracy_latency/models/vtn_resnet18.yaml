# The VTN with timm's resnet18 as its spatial encoder (random weights unless pretrained: true); add after a
# data set's config, e.g.  eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/vtn_resnet18.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: resnet18
