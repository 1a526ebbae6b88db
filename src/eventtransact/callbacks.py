"""Callbacks: tell the user where a run's files are."""

from __future__ import annotations

from pathlib import Path

import lightning as L


class RunFolder(L.Callback):
    """Prints the run folder at the start and the checkpoints at the end of ``fit``, and records the
    latest run folder in ``<logger save_dir>/<name>/LATEST`` so scripts can find ``best.ckpt``."""

    def _folder(self, trainer: L.Trainer) -> Path:
        """The run folder. ``trainer.log_dir`` is a collective (a broadcast): call it on every process."""
        return Path(trainer.log_dir or trainer.default_root_dir).resolve()

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        folder = self._folder(trainer)
        if not trainer.is_global_zero:
            return
        folder.mkdir(parents=True, exist_ok=True)
        (folder.parent / "LATEST").write_text(str(folder) + "\n")
        print(f"run folder: {folder}")

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        folder = self._folder(trainer)
        if not trainer.is_global_zero:
            return
        cb = trainer.checkpoint_callback
        if cb is not None:
            print(f"best checkpoint ({cb.monitor}={_fmt(cb.best_model_score)}): {cb.best_model_path}")
            if getattr(cb, "last_model_path", ""):
                print(f"last checkpoint: {cb.last_model_path}")
        print(f"run folder: {folder}")


def _fmt(score) -> str:
    return "n/a" if score is None else f"{float(score):.4f}"
