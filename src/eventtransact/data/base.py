"""The base data module: any data set of (event recording, label) to batches of clips.

A data set module only says where its recordings and labels are (:meth:`EventDataModule.recordings`),
its ``sensor_size`` and its ``classes``; clip sampling, frame making, augmentation, the twin view and
multi-clip testing live here.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
from torch.utils.data import DataLoader

from eventtransact.data.dataset import (
    BalancedEpochSampler,
    ClipDataset,
    EpochSampler,
    Recording,
    ShardSampler,
    collate,
)
from eventtransact.data.event_transforms import EventTransform, dataclass_arg, resolve_event_transform
from eventtransact.data.splits import check_class_coverage
from eventtransact.data.transforms import DEFAULT_TWIN, EventAugment, EventCutMix, FrameSpec, SpatialAugment
from eventtransact.events.filters import check_filter_us

SPLITS = ("train", "val", "test")


class ResumableLoader(DataLoader):
    """The training DataLoader of a fit, resumable mid-epoch. Its sampler asks, when a pass starts, how many
    batches of the epoch the fit loop has done (:meth:`EventDataModule._done_items`: 0 on a new epoch, the
    checkpoint's count when a fit resumes) and leaves those out, so a resumed fit sees the rest of the same order.
    The state methods make Lightning treat it as resumable (the count itself lives in the fit loop's state). Only
    the first pass after a restore skips, so another pass over the loader (a calibration) sees the whole epoch."""

    def state_dict(self) -> dict:
        return {"epoch": int(getattr(self.sampler, "epoch", 0))}

    def load_state_dict(self, state: dict) -> None:
        pass


class EventDataModule(L.LightningDataModule):
    """Batches of clips from labelled event recordings.

    Args:
        root: the data set's folder (``--data.root PATH`` points any config at the user's copy).
        frames: how clips are made (frames, spacing, window ``rho``, size, normalisation).
        twin: augmentation of the twin view for ``L_EC`` (``None``: no twin view).
        view_aug: optional (milder) augmentation of the first view.
        spatial: crop/scale/translation applied identically to both views (training only).
        make_twin: compute the twin view (the CLI turns it off when ``alpha = 0``).
        batch_size, num_workers: DataLoader settings (``eval_batch_size`` defaults to ``batch_size``).
        test_clips: clips per recording at test time, uniformly spaced (the paper: 5).
        val_clips: clips per recording at validation time.
        seed: seeds the per-sample generators and the shuffling order.
        balanced: draw training samples class-balanced (each class equally often per epoch, with
            replacement, seeded by ``(seed, epoch)``) instead of one pass over the samples.
        event_transform: a callable applied to each sample's events before binning, taking and returning a
            structured event array; in a config or on the command line its import path, e.g.
            ``--data.event_transform=tonic.transforms.Denoise(filter_time=10000)``, a
            ``{class_path, init_args}`` mapping or a list of them (applied in order; see
            :mod:`eventtransact.data.event_transforms`); not stored in checkpoints.
        denoise_us: run the background-activity filter (:mod:`eventtransact.events.filters`) on every
            recording before binning: an event is kept when a neighbouring pixel fired in the ``denoise_us``
            microseconds before it (``None``: off). Stored in checkpoints; ``eventtransact stream`` runs
            the same filter on the live events.
        mix: :class:`~eventtransact.data.transforms.EventCutMix` of training samples (``None``: off); the
            batches then carry ``mix_label`` and ``mix_weight`` and the cross-entropy weighs the two labels.

    A validation or test split without a sample of every class is a
    :class:`~eventtransact.data.splits.SplitWarning` at setup (the default checkpoint monitor,
    ``val/macro_acc``, is only as good as the classes it sees).
    """

    sensor_size: tuple[int, int] = (128, 128)
    classes: tuple[str, ...] = ()

    def __init__(
        self,
        root: str = ".",
        frames: FrameSpec = FrameSpec(),
        twin: EventAugment | None = DEFAULT_TWIN,
        view_aug: EventAugment | None = None,
        spatial: SpatialAugment = SpatialAugment(),
        make_twin: bool = True,
        batch_size: int = 8,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        test_clips: int = 5,
        val_clips: int = 1,
        seed: int = 0,
        pin_memory: bool = False,
        balanced: bool = False,
        event_transform: EventTransform | None = None,
        denoise_us: float | None = None,
        mix: EventCutMix | None = None,
    ) -> None:
        super().__init__()
        # stored in checkpoints: how clips were made (a transform object is not: checkpoints hold plain data)
        self.save_hyperparameters(ignore=["event_transform"])
        self.event_transform = resolve_event_transform(event_transform)  # a bad name fails here, naming the option
        frames = dataclass_arg(frames, FrameSpec, "frames")
        spatial = dataclass_arg(spatial, SpatialAugment, "spatial")
        twin, view_aug = dataclass_arg(twin, EventAugment, "twin"), dataclass_arg(view_aug, EventAugment, "view_aug")
        mix = dataclass_arg(mix, EventCutMix, "mix")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got {num_workers}")
        if test_clips < 1 or val_clips < 1:
            raise ValueError(f"test_clips and val_clips must be >= 1, got {test_clips} and {val_clips}")
        self.root = Path(root).expanduser()
        self.frames = frames
        self.twin = twin if make_twin else None
        self.view_aug = view_aug
        self.spatial = spatial
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.test_clips = test_clips
        self.val_clips = val_clips
        self.seed = seed
        self.pin_memory = pin_memory
        self.balanced = balanced
        if denoise_us is not None:
            check_filter_us(denoise_us, "denoise_us")  # a number of microseconds >= 1, or null (no filter)
        self.denoise_us = denoise_us
        self.mix = mix
        self.datasets: dict[str, ClipDataset] = {}

    # -- what a data set module provides -------------------------------------------------------
    def recordings(self, split: str) -> list[Recording]:
        """The labelled recordings of ``split`` (``train``, ``val`` or ``test``)."""
        raise NotImplementedError(f"{type(self).__name__} must implement recordings(split)")

    # -- derived facts -------------------------------------------------------------------------
    @property
    def num_classes(self) -> int:
        return len(self.classes)

    @property
    def num_frames(self) -> int:
        return self.frames.n_frames

    @property
    def img_size(self) -> int:
        return self.frames.img_size

    @property
    def in_chans(self) -> int:
        return self.frames.channels

    # -- Lightning hooks -----------------------------------------------------------------------
    def setup(self, stage: str | None = None) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("test",)}
        trainer = getattr(self, "trainer", None)
        if stage == "fit" and trainer is not None and trainer.limit_val_batches == 0:
            wanted["fit"] = ("train",)  # validation is off: no validation split is built (nor warned about)
        for split in wanted.get(stage, SPLITS) if stage else SPLITS:
            if split not in self.datasets:
                self.datasets[split] = self.make_dataset(split)

    def make_dataset(self, split: str) -> ClipDataset:
        """Build the clip dataset of ``split``; an empty split is an error naming the module and folder."""
        recs = self.recordings(split)
        if not recs:
            hint = ("; pass --data.test_all=true to test every recording under root, or give the split "
                    "(test_fraction, test_list)") if split == "test" and hasattr(self, "test_all") else ""
            raise ValueError(f"{type(self).__name__}: the {split} split is empty (root={self.root}){hint}")
        if split != "train" and self.classes:
            check_class_coverage(type(self).__name__, split, recs, self.classes)
        train = split == "train"
        return ClipDataset(
            recs,
            self.sensor_size,
            self.frames,
            train=train,
            seed=self.seed,
            twin=self.twin,
            view_aug=self.view_aug,
            spatial=self.spatial,
            mix=self.mix,
            balanced=self.balanced,
            n_clips=self.test_clips if split == "test" else self.val_clips,
            event_transform=self.event_transform,
            denoise_us=self.denoise_us,
        )

    def _world(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        if trainer is None:
            return 1, 0
        return int(trainer.world_size), int(trainer.global_rank)

    def _done_items(self) -> int:
        """Training samples of the current epoch already used, for the first pass after a restore (0 for every
        other pass): the fit loop's batches of the epoch, restored from the checkpoint, times the batch size."""
        trainer = getattr(self, "trainer", None)
        if trainer is None or not getattr(self, "_resume_pending", False):
            return 0
        self._resume_pending = False
        return int(trainer.fit_loop.epoch_loop.batch_progress.current.ready) * self.batch_size

    def _loader(self, split: str, sampler, batch_size: int, drop_last: bool = False) -> DataLoader:
        if split not in self.datasets:
            self.datasets[split] = self.make_dataset(split)
        train = split == "train" and getattr(self, "trainer", None) is not None
        return (ResumableLoader if train else DataLoader)(
            self.datasets[split],
            batch_size=batch_size,
            sampler=sampler,
            num_workers=self.num_workers,
            collate_fn=collate,
            pin_memory=self.pin_memory,
            drop_last=drop_last,
            persistent_workers=False,
        )

    def train_dataloader(self) -> DataLoader:
        ds = self.datasets.get("train") or self.make_dataset("train")
        self.datasets["train"] = ds
        world, rank = self._world()
        if self.balanced:
            labels = [r.label for r in ds.recordings]
            sampler = BalancedEpochSampler(labels, num_replicas=world, rank=rank, seed=self.seed)
        else:
            sampler = EpochSampler(ds, num_replicas=world, rank=rank, shuffle=True, seed=self.seed, drop_last=False)
        sampler.skip_fn = self._done_items  # a fit resumed mid-epoch goes on where it stopped
        return self._loader("train", sampler, self.batch_size, drop_last=len(ds) > self.batch_size * world)

    def _eval_loader(self, split: str) -> DataLoader:
        ds = self.datasets.get(split) or self.make_dataset(split)
        self.datasets[split] = ds
        world, rank = self._world()
        return self._loader(split, ShardSampler(ds, world, rank), self.eval_batch_size)

    def val_dataloader(self) -> DataLoader:
        return self._eval_loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._eval_loader("test")

    def predict_dataloader(self) -> DataLoader:
        return self._eval_loader("test")

    def state_dict(self) -> dict:
        """Saved in checkpoints: the class names, so a test folder can be mapped to them by name."""
        return {"classes": list(self.classes), "sensor_size": list(self.sensor_size)}

    def load_state_dict(self, state: dict) -> None:
        """Lightning restores a checkpoint: the next training pass resumes mid-epoch (see :meth:`_done_items`)."""
        self._resume_pending = True
