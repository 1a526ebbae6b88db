# The VTN with timm's resnet18 as its spatial encoder and two coordinate channels (each pixel's x and y, CoordConv)
# beside the two polarities, so that the pooled frame embedding can say where in the frame events were; add after a
# data set's config, e.g.  eventtransact fit --config configs/accuracy_latency/synthetic.yaml --config configs/accuracy_latency/models/vtn_resnet18_coords.yaml
model:
  model:
    class_path: eventtransact.models.VTN
    init_args:
      backbone: resnet18
      coord_channels: true
