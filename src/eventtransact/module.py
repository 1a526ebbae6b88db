"""The LightningModule: VTN trained with ``L = L_C + alpha * L_EC``, metrics, multi-clip testing."""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path

import lightning as L
import torch
import torch.nn.functional as F
from lightning.pytorch.cli import LRSchedulerCallable, OptimizerCallable
from torchmetrics import MeanMetric
from torchmetrics.classification import MulticlassAccuracy, MulticlassConfusionMatrix

from eventtransact.losses import LOSS_VARIANTS, event_contrastive_loss
from eventtransact.models import VTN
from eventtransact.schedules import WarmupCosineLR


def default_optimizer(params: Iterable) -> torch.optim.Optimizer:
    """Adam as in the paper: lr 4e-5, betas (0.9, 0.999), eps 1e-8."""
    return torch.optim.Adam(params, lr=4e-5, betas=(0.9, 0.999), eps=1e-8)


class EventTransAct(L.LightningModule):
    """Trains an injected :class:`~eventtransact.models.VTN` with cross-entropy plus ``alpha * L_EC``.

    Args:
        model: the VTN (its projection head P makes the ``z`` of ``L_EC``).
        alpha: weight of ``L_EC`` (paper: 1); 0 turns it off and the twin view is not used.
        tau: temperature of ``L_EC`` (paper: 0.1).
        loss_variant: ``paper`` (Eq. 2 as written) or ``released`` (the authors' code: NT-Xent style).
        optimizer: a callable that takes the parameters (LightningCLI ``OptimizerCallable``).
        warmup_epochs: linear warm-up epochs of the default warm-up + cosine schedule (paper: 10).
        scheduler: a callable that takes the optimizer and replaces the default schedule
            (stepped per epoch); ``None`` keeps warm-up + cosine (stepped per batch).
        min_lr_ratio: the cosine's final learning rate as a fraction of the base.
        label_smoothing: of the cross-entropy.
        class_names: for the confusion matrix; the data module's classes are used when empty.
    """

    def __init__(
        self,
        model: VTN,
        alpha: float = 1.0,
        tau: float = 0.1,
        loss_variant: str = "paper",
        optimizer: OptimizerCallable = default_optimizer,
        warmup_epochs: float = 10.0,
        scheduler: LRSchedulerCallable | None = None,
        min_lr_ratio: float = 0.0,
        label_smoothing: float = 0.0,
        class_names: list[str] | None = None,
    ) -> None:
        super().__init__()
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        if tau <= 0:
            raise ValueError(f"tau must be > 0, got {tau}")
        if loss_variant not in LOSS_VARIANTS:
            raise ValueError(f"loss_variant must be one of {sorted(LOSS_VARIANTS)}, got {loss_variant!r}")
        if alpha > 0 and model.projector is None:
            raise ValueError("alpha > 0 needs a projection head: build the VTN with proj_dim (e.g. 128)")
        self.save_hyperparameters(ignore=["model", "optimizer", "scheduler"])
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
        n = model.num_classes
        self.train_acc = MulticlassAccuracy(n, average="micro")
        self.val_acc = MulticlassAccuracy(n, average="micro")
        self.val_loss = MeanMetric()  # reduced over processes once per epoch (shards may differ in length)
        self.test_acc = MulticlassAccuracy(n, average="micro")
        self.test_confmat = MulticlassConfusionMatrix(n)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        """Store the VTN's constructor arguments, so :func:`eventtransact.checkpoint.load_trained` can
        rebuild it (kept out of ``hyper_parameters``, which the CLI reads back as options)."""
        checkpoint["vtn_config"] = dict(self.model.config)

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
        x = torch.cat([clip, batch["twin"]]) if use_ec else clip
        feats = self.model.forward_features(x)  # (B or 2B, n, D)
        logits = self.model.forward_head(self.model.forward_temporal(feats[:B]))
        loss_c = F.cross_entropy(logits, y, label_smoothing=self.label_smoothing)
        loss = loss_c
        if use_ec:
            z = self.model.project(feats)  # (2B, n, 128)
            loss_ec = event_contrastive_loss(z[:B], z[B:], tau=self.tau, **self.loss_kwargs)
            loss = loss_c + self.alpha * loss_ec
            self.log("train/loss_ec", loss_ec, batch_size=B)
        self.train_acc(logits.detach(), y)
        self.log("train/loss_c", loss_c, batch_size=B)
        self.log("train/loss", loss, prog_bar=True, batch_size=B)
        self.log("train/acc", self.train_acc, prog_bar=True, on_step=False, on_epoch=True, batch_size=B)
        return loss

    def clip_probabilities(self, clips: torch.Tensor) -> torch.Tensor:
        """``(B, k, n, C, H, W)`` -> class probabilities averaged over the ``k`` clips ``(B, classes)``."""
        B, k = clips.shape[:2]
        logits = self(clips.flatten(0, 1))
        return logits.softmax(-1).view(B, k, -1).mean(1)

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        probs = self.clip_probabilities(batch["clip"])
        y = batch["label"]
        self.val_acc(probs, y)
        self.val_loss(F.nll_loss(probs.clamp_min(1e-8).log(), y), weight=y.shape[0])
        self.log("val/loss", self.val_loss, on_step=False, on_epoch=True, batch_size=y.shape[0])
        self.log("val/acc", self.val_acc, prog_bar=True, on_step=False, on_epoch=True, batch_size=y.shape[0])

    def test_step(self, batch: dict, batch_idx: int) -> None:
        probs = self.clip_probabilities(batch["clip"])
        y = batch["label"]
        self.test_acc(probs, y)
        self.test_confmat(probs, y)
        self.log("test/acc", self.test_acc, on_step=False, on_epoch=True, batch_size=y.shape[0])

    def predict_step(self, batch: dict, batch_idx: int) -> dict:
        probs = self.clip_probabilities(batch["clip"])
        return {"index": batch["index"], "label": batch["label"], "probs": probs, "pred": probs.argmax(-1)}

    # -- test artefacts ------------------------------------------------------------------------
    def _class_names(self) -> list[str]:
        if self.class_names:
            return self.class_names
        dm = getattr(self.trainer, "datamodule", None)
        names = list(getattr(dm, "classes", ()) or ())
        return names if len(names) == self.model.num_classes else [str(i) for i in range(self.model.num_classes)]

    def on_test_epoch_end(self) -> None:
        cm = self.test_confmat.compute().cpu()
        self.test_confmat.reset()
        folder = Path(self.trainer.log_dir or self.trainer.default_root_dir)  # a broadcast: on every process
        if self.trainer.is_global_zero:
            paths = save_confusion_matrix(cm, self._class_names(), folder)
            self.print(f"confusion matrix: {paths[0]} and {paths[1]}")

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


def save_confusion_matrix(cm: torch.Tensor, class_names: list[str], folder: Path) -> tuple[Path, Path]:
    """Write ``confusion_matrix.csv`` (rows = true, columns = predicted) and ``confusion_matrix.png``."""
    folder.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = folder / "confusion_matrix.csv", folder / "confusion_matrix.png"
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["true \\ predicted", *class_names])
        for name, row in zip(class_names, cm.tolist(), strict=True):
            w.writerow([name, *row])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(class_names)
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * n, 0.8 + 0.5 * n), dpi=120)
    norm = cm.float() / cm.sum(1, keepdim=True).clamp_min(1)
    ax.imshow(norm.numpy(), cmap="Blues", vmin=0, vmax=1)
    for i in range(n):
        for j in range(n):
            v = int(cm[i, j])
            if v:
                ax.text(j, i, str(v), ha="center", va="center", fontsize=8, color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(n), class_names, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), class_names, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    acc = float(cm.diag().sum() / cm.sum().clamp_min(1))
    ax.set_title(f"test accuracy {100 * acc:.1f} % ({int(cm.sum())} recordings)", fontsize=9)
    fig.tight_layout()
    fig.savefig(png_path)
    plt.close(fig)
    return csv_path, png_path
