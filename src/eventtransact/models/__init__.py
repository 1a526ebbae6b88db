"""Models: the VTN (timm spatial encoder, Longformer-style temporal encoder, heads)."""

from . import encoders  # noqa: F401  (registers the EventCNN encoders in timm)
from .baselines import BASELINES, VideoBaseline, VideoClassifier, build_baseline, count_parameters
from .heads import ClassificationHead, ProjectionHead
from .logits import ClipLogits
from .temporal import LongformerTemporalEncoder, TemporalBlock, longformer_attention_mask
from .vtn import VTN, LoadReport, SpatialEncoder, VTNOutput, load_pretrained_weights

__all__ = [
    "BASELINES",
    "VTN",
    "ClassificationHead",
    "ClipLogits",
    "LoadReport",
    "LongformerTemporalEncoder",
    "ProjectionHead",
    "SpatialEncoder",
    "TemporalBlock",
    "VideoBaseline",
    "VideoClassifier",
    "VTNOutput",
    "build_baseline",
    "count_parameters",
    "load_pretrained_weights",
    "longformer_attention_mask",
]
