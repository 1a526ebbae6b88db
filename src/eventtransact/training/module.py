"""The LightningModule: VTN trained with ``L = L_C + alpha * L_EC``, metrics, multi-clip testing."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import fields

import lightning as L
import torch
import torch.nn.functional as F
from lightning.pytorch.cli import LRSchedulerCallable, OptimizerCallable
from torchmetrics import MeanMetric
from torchmetrics.classification import MulticlassAccuracy

from eventtransact.deploy.inference import check_shifts, shifted_views
from eventtransact.models import VTN, VideoClassifier
from eventtransact.training.checkpoint import InitReport, check_exclude, init_from_checkpoint
from eventtransact.training.distill import TEACHER_PRECISIONS, Teacher, load_teacher
from eventtransact.training.losses import LOSS_VARIANTS, distillation_loss, event_contrastive_loss
from eventtransact.training.reports import capped_report, evaluation_report, first_of_each
from eventtransact.training.schedules import WarmupCosineLR, ramp


def default_optimizer(params: Iterable) -> torch.optim.Optimizer:
    """Adam as in the paper: lr 4e-5, betas (0.9, 0.999), eps 1e-8."""
    return torch.optim.Adam(params, lr=4e-5, betas=(0.9, 0.999), eps=1e-8)


def mixed_cross_entropy(logits: torch.Tensor, y: torch.Tensor, y_mix: torch.Tensor | None = None,
                        weight: torch.Tensor | None = None, label_smoothing: float = 0.0) -> torch.Tensor:
    """Cross-entropy against ``y``; with a mix (``y_mix``, per-sample ``weight`` in [0, 1]) each sample's loss is
    ``(1 - w) CE(y) + w CE(y_mix)``, averaged over the batch."""
    if y_mix is None:
        return F.cross_entropy(logits, y, label_smoothing=label_smoothing)
    if weight is None:
        raise ValueError("mixed_cross_entropy: y_mix needs its per-sample weight")
    ce_y = F.cross_entropy(logits, y, label_smoothing=label_smoothing, reduction="none")
    ce_mix = F.cross_entropy(logits, y_mix, label_smoothing=label_smoothing, reduction="none")
    w = weight.to(ce_y.dtype)
    return ((1 - w) * ce_y + w * ce_mix).mean()


class EventTransAct(L.LightningModule):
    """Trains an injected :class:`~eventtransact.models.VTN` with cross-entropy plus ``alpha * L_EC``.

    Args:
        model: the VTN (its projection head P makes the ``z`` of ``L_EC``).
        alpha: weight of ``L_EC`` (paper: 1); 0 turns it off and the twin view is not used.
        tau: temperature of ``L_EC`` (paper: 0.1).
        loss_variant: ``paper`` (Eq. 2 as written), ``released`` (the authors' code: NT-Xent style), or another
            preset of :data:`eventtransact.training.losses.LOSS_VARIANTS` (``paper_mean``, ``released_batch``,
            ``released_other_clips``).
        optimizer: a callable that takes the parameters (LightningCLI ``OptimizerCallable``).
        warmup_epochs: linear warm-up epochs of the default warm-up + cosine schedule (paper: 10).
        scheduler: a callable that takes the optimizer and replaces the default schedule
            (stepped per epoch); ``None`` keeps warm-up + cosine (stepped per batch).
        min_lr_ratio: the cosine's final learning rate as a fraction of the base.
        label_smoothing: of the cross-entropy.
        class_names: for the confusion matrix; the data module's classes are used when empty.
        grad_norm_every: every this many training steps, log the gradient norms of ``L_C`` and of
            ``alpha * L_EC`` at the spatial encoder (``train/grad_norm_c``, ``train/grad_norm_ec``), to see
            which term drives the frame embeddings (an extra backward pass on those steps; 0: off).
        alpha_warmup_epochs: ramp ``alpha`` linearly from 0 over this many epochs (0: the full weight from
            the start), so the contrastive pull starts once the classifier has begun to learn.
        test_shifts: test-time augmentation: every clip of ``test`` (and of Lightning's ``predict`` step) is also
            read moved by each of these whole-pixel ``[dx, dy]`` offsets (``[0, 0]``: as it is; list it to keep
            the clip itself), and the class probabilities are averaged over the offsets and clips
            (:func:`~eventtransact.deploy.inference.shifted_views`). ``None``: each clip once. Validation, streaming
            and exported models read each clip once.
        init_from: a trained checkpoint (of ``eventtransact fit``, or a state dict) to start a new fit from: every
            tensor whose name and shape match is loaded before the first step, the classifier only when the file
            was trained on the same classes in the same order (:func:`~eventtransact.training.checkpoint.init_from_checkpoint`);
            the report is printed and stored in the new checkpoints (``init_from``). A resumed fit
            (``--ckpt_path``) keeps its own weights and does not read it. ``None``: fresh weights.
        init_exclude: glob patterns of the model's keys not to take from ``init_from`` (``["temporal.*"]``).
        distill_from: a trained checkpoint (of ``eventtransact fit``, any model) to distil from: the classification
            loss becomes ``(1 - w) CE + w T^2 KL(teacher || student)`` at temperature ``T``, the teacher reading each
            training clip as the student does (:mod:`eventtransact.training.distill`). It must have been trained on the same
            classes with the same ``data.frames``; it is loaded when a fit starts or resumes, and is never part of
            the student's checkpoints or exports. ``None``: no teacher.
        distill_weight: ``w`` above, in [0, 1] (1: the teacher's soft labels only).
        distill_temperature: ``T`` above (> 0).
        distill_precision: the teacher's forward pass in float32 (``"32"``) or under bf16 autocast (``"bf16"``:
            about twice as fast on CPUs with bf16 matrix units; its soft labels move by bf16 rounding).
    """

    def __init__(
        self,
        model: VTN | VideoClassifier,
        alpha: float = 1.0,
        tau: float = 0.1,
        loss_variant: str = "paper",
        optimizer: OptimizerCallable = default_optimizer,
        warmup_epochs: float = 10.0,
        scheduler: LRSchedulerCallable | None = None,
        min_lr_ratio: float = 0.0,
        label_smoothing: float = 0.0,
        class_names: list[str] | None = None,
        grad_norm_every: int = 0,
        alpha_warmup_epochs: float = 0.0,
        test_shifts: list[list[int]] | None = None,
        init_from: str | None = None,
        init_exclude: list[str] | None = None,
        distill_from: str | None = None,
        distill_weight: float = 0.5,
        distill_temperature: float = 2.0,
        distill_precision: str = "32",
    ) -> None:
        super().__init__()
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        if tau <= 0:
            raise ValueError(f"tau must be > 0, got {tau}")
        if loss_variant not in LOSS_VARIANTS:
            raise ValueError(f"loss_variant must be one of {sorted(LOSS_VARIANTS)}, got {loss_variant!r}")
        if not 0.0 <= distill_weight <= 1.0:
            raise ValueError(f"distill_weight must be in [0, 1], got {distill_weight}")
        if not distill_temperature > 0:
            raise ValueError(f"distill_temperature must be > 0, got {distill_temperature}")
        if distill_precision not in TEACHER_PRECISIONS:
            raise ValueError(f"distill_precision must be one of {list(TEACHER_PRECISIONS)}, got {distill_precision!r}")
        if alpha > 0 and not isinstance(model, VTN):
            raise ValueError(f"alpha > 0 needs per-frame embeddings (a VTN); {type(model).__name__} has none: "
                             "set alpha: 0")
        if alpha > 0 and model.projector is None:
            raise ValueError("alpha > 0 needs a projection head: build the VTN with proj_dim (e.g. 128)")
        # test_shifts is a test protocol, not part of the trained model: kept out of the checkpoint's hyperparameters,
        # which LightningCLI reads back over the command line, so `test --ckpt_path ... --model.test_shifts=...` holds
        # so are the weights a fit started from (read once, when a new fit starts; its checkpoints hold the record)
        # and the teacher's path: a test of the student reads no teacher (a resumed fit is given it again)
        self.save_hyperparameters(ignore=["model", "optimizer", "scheduler", "test_shifts", "init_from",
                                          "init_exclude", "distill_from"])
        self.model = model
        self.alpha = alpha
        self.tau = tau
        self.loss_kwargs = dict(LOSS_VARIANTS[loss_variant])
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        self.warmup_epochs = warmup_epochs
        self.min_lr_ratio = min_lr_ratio
        self.label_smoothing = label_smoothing
        self.class_names = list(class_names or [])
        if grad_norm_every < 0:
            raise ValueError(f"grad_norm_every must be >= 0, got {grad_norm_every}")
        if alpha_warmup_epochs < 0:
            raise ValueError(f"alpha_warmup_epochs must be >= 0, got {alpha_warmup_epochs}")
        self.alpha_warmup_epochs = alpha_warmup_epochs
        self.test_shifts = None if test_shifts is None else check_shifts(test_shifts)
        self.grad_norm_every = grad_norm_every
        self.init_from = init_from
        self.init_exclude = list(init_exclude or [])
        check_exclude(model, self.init_exclude)  # a typo fails here, not after the data is prepared
        self.init_report: InitReport | None = None
        self.distill_from = distill_from
        self.distill_weight = distill_weight
        self.distill_temperature = distill_temperature
        self.distill_precision = distill_precision
        self.teacher: Teacher | None = None  # while fitting: a plain attribute, not a submodule
        self._distill_record: dict | None = None  # a restored checkpoint's ``distilled_from``
        self._restored = False  # set when a checkpoint's state is loaded (a resumed fit, a test)
        n = model.num_classes
        self.train_acc = MulticlassAccuracy(n, average="micro")
        self.val_acc = MulticlassAccuracy(n, average="micro")
        # balanced accuracy: the mean of per-class recalls over the classes present, so a constant
        # prediction scores 1 / classes, not the majority share (the default checkpoint monitor)
        self.val_macro_acc = MulticlassAccuracy(n, average="macro")
        self.val_loss = MeanMetric()  # reduced over processes once per epoch (shards may differ in length)
        # the test figures come from the test report (each sample counted once, however the processes padded)
        self._test_outputs: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        # frames.max_events: per sample, the events in its windows and those counted, batch by batch as _test_outputs
        self._test_capped: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.test_report: dict | None = None

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        """Store the VTN's constructor arguments, so :func:`eventtransact.training.checkpoint.load_trained` can
        rebuild it (kept out of ``hyper_parameters``, which the CLI reads back as options)."""
        if isinstance(self.model, VTN):
            checkpoint["vtn_config"] = dict(self.model.config)
        else:
            checkpoint["model_config"] = {"class": type(self.model).__name__, **self.model.config}
        if self.init_report is not None:
            checkpoint["init_from"] = self.init_report.as_dict()
        if self.distill_from is not None:
            checkpoint["distilled_from"] = {"path": str(self.distill_from), "weight": self.distill_weight,
                                            "temperature": self.distill_temperature,
                                            "precision": self.distill_precision}

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        """A resumed fit keeps the record of the weights its first fit started from."""
        self._restored = True
        distilled = checkpoint.get("distilled_from")
        self._distill_record = dict(distilled) if isinstance(distilled, dict) else None
        record = checkpoint.get("init_from")
        if isinstance(record, dict):
            known = {f.name for f in fields(InitReport)}
            self.init_report = InitReport(**{k: v for k, v in record.items() if k in known})

    def on_fit_start(self) -> None:
        """A new fit with ``init_from`` starts from those weights (after the trainer's restore: a resumed fit has
        restored its own, and reads nothing); a fit with ``distill_from`` (new or resumed) loads its teacher."""
        if self.distill_from is not None:
            self._load_teacher()
        elif self._restored and self._distill_record and self.distill_weight > 0:
            raise ValueError(f"this fit resumes a checkpoint distilled from {self._distill_record.get('path')}, but "
                             "model.distill_from is not given: pass it again (--model.distill_from=PATH), or "
                             "--model.distill_weight=0 to go on without a teacher")
        if self.init_from is None or self._restored:
            return
        self.init_report = init_from_checkpoint(self.model, self.init_from, self._class_names(), self.init_exclude)
        if self.trainer.is_global_zero:
            print(self.init_report, flush=True)

    def on_fit_end(self) -> None:
        """The teacher's memory is not held after the fit."""
        self.teacher = None

    def _load_teacher(self) -> None:
        """The teacher of ``distill_from``, checked against the data module's classes and clips, on this device."""
        dm = getattr(self.trainer, "datamodule", None)
        frames = getattr(dm, "frames", None)
        self.teacher = load_teacher(self.distill_from, self._class_names(), frames, self.distill_precision)
        self.teacher.to(self.device)
        if self.trainer.is_global_zero:
            print(f"distilling from {self.distill_from} (weight {self.distill_weight}, temperature "
                  f"{self.distill_temperature}, teacher in {self.distill_precision})", flush=True)

    def configure_callbacks(self) -> list[L.Callback]:
        """A VTN with ``frame_norm`` gets its statistics recomputed before validation and at each epoch's end."""
        from eventtransact.models import FrameNorm
        from eventtransact.training.callbacks import FrameNormCalibration

        if any(isinstance(m, FrameNorm) for m in self.model.modules()):
            return [FrameNormCalibration()]
        return []

    # -- steps ---------------------------------------------------------------------------------
    def forward(self, clip: torch.Tensor) -> torch.Tensor:
        """Clip ``(B, n, C, H, W)`` -> logits ``(B, num_classes)``."""
        return self.model(clip).logits

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        clip, y = batch["clip"], batch["label"]  # (B, n, C, H, W), (B,)
        use_ec = self.alpha > 0
        if use_ec and "twin" not in batch:
            raise ValueError("alpha > 0 but the batch has no twin view: enable the data module's twin/make_twin")
        B = clip.shape[0]
        if use_ec:
            feats = self.model.forward_features(torch.cat([clip, batch["twin"]]))  # (2B, n, D)
            logits = self.model.forward_head(self.model.forward_temporal(feats[:B]))
        else:
            logits = self.model(clip).logits
        loss_c = mixed_cross_entropy(logits, y, batch.get("mix_label"), batch.get("mix_weight"), self.label_smoothing)
        loss = loss_c
        if self.teacher is not None:
            teacher_logits = self.teacher(clip)
            loss_kd = distillation_loss(logits, teacher_logits, self.distill_temperature)
            loss = (1.0 - self.distill_weight) * loss_c + self.distill_weight * loss_kd
            self.log("train/loss_kd", loss_kd, batch_size=B)
            self.log("train/teacher_acc", (teacher_logits.argmax(-1) == y).float().mean(), on_step=False,
                     on_epoch=True, batch_size=B)
        if use_ec:
            z = self.model.project(feats)  # (2B, n, 128)
            loss_ec = event_contrastive_loss(z[:B], z[B:], tau=self.tau, **self.loss_kwargs)
            alpha = self._alpha_now(batch_idx)
            loss_cls = loss  # the classification term: cross-entropy, with the teacher's share where distilling
            loss = loss_cls + alpha * loss_ec
            self.log("train/loss_ec", loss_ec, batch_size=B)
            if self.alpha_warmup_epochs:
                self.log("train/alpha", alpha, batch_size=B)
            if self.grad_norm_every and batch_idx % self.grad_norm_every == 0:
                self._log_grad_norms(loss_cls, alpha * loss_ec, B)
        self.train_acc(logits.detach(), y)
        self.log("train/loss_c", loss_c, batch_size=B)
        self.log("train/loss", loss, prog_bar=True, batch_size=B)
        self.log("train/acc", self.train_acc, prog_bar=True, on_step=False, on_epoch=True, batch_size=B)
        return loss

    def _alpha_now(self, batch_idx: int) -> float:
        """``alpha``, ramped linearly over the first ``alpha_warmup_epochs`` epochs."""
        if not self.alpha_warmup_epochs:
            return self.alpha
        batches = getattr(self.trainer, "num_training_batches", 0) if self._trainer is not None else 0
        per_epoch = batches if isinstance(batches, int) and batches > 0 else 1
        return ramp(self.alpha, self.alpha_warmup_epochs, self.current_epoch + batch_idx / per_epoch)

    def _log_grad_norms(self, loss_c: torch.Tensor, loss_ec: torch.Tensor, batch_size: int) -> None:
        """The norms of d(loss_c)/dF and d(alpha * loss_ec)/dF over the spatial encoder's parameters."""
        params = [p for p in self.model.spatial.parameters() if p.requires_grad]
        if not params:
            return
        for name, value in (("c", loss_c), ("ec", loss_ec)):
            grads = torch.autograd.grad(value, params, retain_graph=True, allow_unused=True)
            norm = torch.sqrt(sum((g.detach().float() ** 2).sum() for g in grads if g is not None))
            self.log(f"train/grad_norm_{name}", norm, batch_size=batch_size)

    def clip_probabilities(self, clips: torch.Tensor, shifts: list[tuple[int, int]] | None = None) -> torch.Tensor:
        """``(B, k, n, C, H, W)`` -> class probabilities averaged over the ``k`` clips ``(B, classes)``; with
        ``shifts``, over each clip moved by each offset too (one offset at a time: the batch's memory, not times
        the offsets)."""
        from eventtransact.deploy.inference import average_clip_probabilities

        if shifts is not None:
            return torch.stack([self.clip_probabilities(shifted_views(clips, [s])) for s in shifts]).mean(0)
        B, k = clips.shape[:2]
        return average_clip_probabilities(self(clips.flatten(0, 1)).view(B, k, -1))

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        probs = self.clip_probabilities(batch["clip"])
        y = batch["label"]
        self.val_acc(probs, y)
        self.val_macro_acc(probs, y)
        self.val_loss(F.nll_loss(probs.clamp_min(1e-8).log(), y), weight=y.shape[0])
        self.log("val/loss", self.val_loss, on_step=False, on_epoch=True, batch_size=y.shape[0])
        self.log("val/acc", self.val_acc, prog_bar=True, on_step=False, on_epoch=True, batch_size=y.shape[0])
        self.log("val/macro_acc", self.val_macro_acc, prog_bar=True, on_step=False, on_epoch=True,
                 batch_size=y.shape[0])

    def test_step(self, batch: dict, batch_idx: int) -> None:
        probs = self.clip_probabilities(batch["clip"], self.test_shifts)
        y = batch["label"]
        index = batch["index"].detach().cpu()
        self._test_outputs.append((index, y.detach().cpu(), probs.detach().float().cpu()))
        if "counted_events" in batch:  # frames.max_events: the events of each clip's windows, and those counted
            self._test_capped.append(tuple(torch.as_tensor(batch[k]).detach().cpu().reshape(len(index), -1).sum(1)
                                           for k in ("window_events", "counted_events")))

    def predict_step(self, batch: dict, batch_idx: int) -> dict:
        probs = self.clip_probabilities(batch["clip"], self.test_shifts)
        return {"index": batch["index"], "label": batch["label"], "probs": probs, "pred": probs.argmax(-1)}

    # -- test artefacts ------------------------------------------------------------------------
    def _class_names(self) -> list[str]:
        if self.class_names:
            return self.class_names
        dm = getattr(self.trainer, "datamodule", None)
        names = list(getattr(dm, "classes", ()) or ())
        return names if len(names) == self.model.num_classes else [str(i) for i in range(self.model.num_classes)]

    def on_test_start(self) -> None:
        self._test_outputs = []
        self._test_capped = []

    def on_test_epoch_end(self) -> None:
        """Sample- and recording-level figures over every process (:func:`~eventtransact.training.reports.evaluation_report`)."""
        outputs, self._test_outputs = self._test_outputs, []
        capped, self._test_capped = self._test_capped, []
        parts = [(outputs, capped)]
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            parts = [None] * torch.distributed.get_world_size()
            torch.distributed.all_gather_object(parts, (outputs, capped))
        rows = [r for part, _ in parts for r in part]
        capped = [c for _, part in parts for c in part]
        if not rows:
            return
        index, labels, probs = (torch.cat(col) for col in zip(*rows, strict=True))
        # torch's DistributedSampler (Lightning's default for a data module of one's own) repeats samples to even
        # out its shards; this project's data modules shard without repeats (ShardSampler). Either way: once each
        keep = first_of_each(index)
        repeated = len(index) - len(keep)
        index, labels, probs = index[keep], labels[keep], probs[keep]
        ds = self._test_dataset()
        names = [ds.recordings[i].name for i in index.tolist()] if ds is not None else [str(i) for i in index.tolist()]
        groups = [ds.recordings[i].group or ds.recordings[i].name for i in index.tolist()] if ds is not None else names
        report = evaluation_report(probs, labels, names, groups, self._class_names())
        report["repeated_samples"] = repeated
        if repeated and self.trainer.is_global_zero:
            print(f"{repeated} test samples repeated by the distributed sampler (to give every process as many) "
                  "were counted once", flush=True)
        if capped:  # row for row with the outputs, so the same rows are kept
            events, counted = (torch.cat(col)[keep].tolist() for col in zip(*capped, strict=True))
            report["max_events"] = capped_report(list(zip(events, counted, strict=True)), self._frames_max_events())
            if self.trainer.is_global_zero:
                print(report["max_events"]["summary"], flush=True)
        # the same values on every process (all gathered above)
        self.log("test/acc", report["sample"]["acc"], sync_dist=True)
        self.log("test/macro_acc", report["sample"]["macro_acc"], sync_dist=True)
        if report["windows"]:
            self.log("test/rec_acc", report["recording"]["acc"], sync_dist=True)
            self.log("test/rec_macro_acc", report["recording"]["macro_acc"], sync_dist=True)
        self.test_report = report  # written to the run folder by eventtransact.training.callbacks.TestReport

    def _frames_max_events(self) -> int | None:
        dm = getattr(self.trainer, "datamodule", None)
        return getattr(getattr(dm, "frames", None), "max_events", None)

    def _test_dataset(self):
        dm = getattr(self.trainer, "datamodule", None)
        ds = getattr(dm, "datasets", {}).get("test") if dm is not None else None
        return ds if ds is not None and hasattr(ds, "recordings") else None

    # -- optimisation --------------------------------------------------------------------------
    def configure_optimizers(self):
        params = [p for p in self.parameters() if p.requires_grad]
        optimizer = self.optimizer_factory(params)
        if self.scheduler_factory is not None:
            return {"optimizer": optimizer, "lr_scheduler": {"scheduler": self.scheduler_factory(optimizer), "interval": "epoch"}}
        total = int(self.trainer.estimated_stepping_batches)
        max_epochs = self.trainer.max_epochs if self.trainer.max_epochs and self.trainer.max_epochs > 0 else 1
        warmup = int(round(total * min(1.0, self.warmup_epochs / max_epochs)))
        scheduler = WarmupCosineLR(optimizer, warmup_steps=warmup, total_steps=total, min_ratio=self.min_lr_ratio)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
