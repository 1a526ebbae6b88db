"""EventTransAct: video-transformer action and gesture recognition from event cameras.

Layers, lowest first: :mod:`~eventtransact.events` (event arrays, readers, binning, filters),
:mod:`~eventtransact.data` (clips, augmentations, data modules), :mod:`~eventtransact.models` (VTN,
baselines), :mod:`~eventtransact.training` (the LightningModule, losses, callbacks, checkpoints),
:mod:`~eventtransact.deploy` (clip averaging, predictions, export), :mod:`~eventtransact.streaming`
(online recognition), :mod:`~eventtransact.viz` (pictures) and :mod:`~eventtransact.commands` (the CLI).
"""

__version__ = "0.1.0"
