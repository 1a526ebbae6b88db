"""Models: the VTN (timm spatial encoder, Longformer-style temporal encoder, heads)."""

from . import encoders  # noqa: F401  (registers the EventCNN encoders in timm)
from .baselines import BASELINES, VideoBaseline, VideoClassifier, build_baseline, count_parameters
from .heads import ClassificationHead, ProjectionHead
from .logits import ClipLogits
from .pretrained import LoadReport, load_pretrained_weights
from .temporal import LongformerTemporalEncoder, TemporalBlock, longformer_attention_mask
from .vtn import VTN, FrameNorm, SpatialEncoder, VTNOutput, recalibrate_frame_norm

__all__ = [
    "BASELINES",
    "VTN",
    "ClassificationHead",
    "ClipLogits",
    "FrameNorm",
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
    "recalibrate_frame_norm",
]
