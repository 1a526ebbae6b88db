"""A run's files: last.ckpt is the latest epoch whatever validation does; a SIGTERM saves it, prints the
command that resumes and exits non-zero; a dry run writes nothing and the CLI prints none of Lightning's
advertisements or deprecation noise."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from eventtransact.training.checkpoint import read_checkpoint


def _epochs_logged(metrics_csv: Path) -> list[int]:
    import csv

    return sorted({int(r["epoch"]) for r in csv.DictReader(metrics_csv.open()) if r.get("epoch")})


def test_last_ckpt_is_the_latest_epoch_when_val_does_not_improve(tmp_path, synthetic_config, tiny_overrides):
    from eventtransact.commands.lightning import run_lightning_cli

    cli = run_lightning_cli(["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.max_epochs=3",
                             "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=1"])
    cb = cli.trainer.checkpoint_callback
    run = Path(cli.trainer.log_dir)
    assert _epochs_logged(run / "metrics.csv") == [0, 1, 2]
    last = read_checkpoint(cb.last_model_path, mmap=True)
    assert Path(cb.last_model_path) == run / "checkpoints" / "last.ckpt"
    assert last["epoch"] == 2 and last["global_step"] == cli.trainer.global_step
    assert [k for k in last["callbacks"] if k.startswith("ModelCheckpoint{")]  # the state key Lightning's callback has
    best = read_checkpoint(cb.best_model_path, mmap=True)
    scores = [float(s) for s in cb.best_k_models.values()]
    assert best["global_step"] <= last["global_step"] and float(cb.best_model_score) == max(scores)
    assert os.stat(cb.last_model_path).st_ino != os.stat(cb.best_model_path).st_ino  # chosen on a monitor: two files


def test_with_no_monitor_last_ckpt_is_a_link_to_best_ckpt_and_a_resumed_fit_keeps_it(
        tmp_path, synthetic_config, tiny_overrides, monkeypatch):
    """checkpoint.monitor null (keep the final epoch): best.ckpt and last.ckpt hold the same state, so last.ckpt is a
    hard link to best.ckpt, not a second copy; a fit resumed from it writes last.ckpt again (no last-v1.ckpt); a
    write of either name alone (as an interruption writes last.ckpt) gets a file of its own even where writes go
    into the existing file (a copy across file systems), leaving the other as it was; where the file system cannot
    link, two files hold the same state."""
    import shutil

    from eventtransact.commands.lightning import run_lightning_cli

    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--checkpoint.monitor=null",
            "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=1"]
    cli = run_lightning_cli([*args, "--trainer.max_epochs=1"])
    folder = Path(cli.trainer.log_dir) / "checkpoints"
    last, best = folder / "last.ckpt", folder / "best.ckpt"
    assert Path(cli.trainer.checkpoint_callback.last_model_path) == last
    assert os.path.samefile(last, best) and os.stat(last).st_nlink == 2
    state = read_checkpoint(last, mmap=True)
    assert state["epoch"] == 0 and state["global_step"] == cli.trainer.global_step
    saved = next(v for k, v in state["callbacks"].items() if k.startswith("ModelCheckpoint{"))
    assert Path(saved["last_model_path"]) == last  # named in the state already, so a resumed fit finds it

    def copy_in_place(src, dst):  # what a move across file systems does: the bytes go into the existing file
        shutil.copyfile(src, dst)
        os.remove(src)
        return dst

    monkeypatch.setattr(shutil, "move", copy_in_place)
    again = run_lightning_cli([*args, "--trainer.max_epochs=2", f"--ckpt_path={last}"])
    assert Path(again.trainer.log_dir) / "checkpoints" == folder
    assert sorted(p.name for p in folder.iterdir()) == ["best.ckpt", "last.ckpt"]
    assert os.path.samefile(last, best) and read_checkpoint(last, mmap=True)["epoch"] == 1

    cb = again.trainer.checkpoint_callback
    cb._last_global_step_saved = -1  # as if the state had moved on since best.ckpt was written
    cb._save_checkpoint(again.trainer, str(last))
    assert not os.path.samefile(last, best) and os.stat(best).st_nlink == 1
    assert read_checkpoint(best, mmap=True)["epoch"] == 1
    assert sorted(p.name for p in folder.iterdir()) == ["best.ckpt", "last.ckpt"]  # no part file left

    def no_links(src, dst):
        raise OSError("hard links not supported")

    monkeypatch.setattr(os, "link", no_links)
    third = run_lightning_cli([*args, "--trainer.max_epochs=3", f"--ckpt_path={last}"])
    assert Path(third.trainer.checkpoint_callback.last_model_path) == last
    assert not os.path.samefile(last, best)
    assert read_checkpoint(last, mmap=True)["epoch"] == read_checkpoint(best, mmap=True)["epoch"] == 2


def _wait_for(path_glob: str, root: Path, proc: subprocess.Popen, limit_s: float = 400) -> Path:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        found = sorted(root.glob(path_glob))
        if found:
            return found[0]
        if proc.poll() is not None:
            raise AssertionError(f"the fit ended (rc {proc.returncode}) before {path_glob} appeared: "
                                 + proc.communicate()[0][-3000:])
        time.sleep(0.5)
    proc.kill()
    raise AssertionError(f"{path_glob} did not appear under {root}")


def test_sigterm_saves_last_ckpt_prints_the_resume_command_and_fails(tmp_path, synthetic_config, tiny_overrides):
    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.max_epochs=1000",
            "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"]
    proc = subprocess.Popen([sys.executable, "-m", "eventtransact", *args], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        last = _wait_for("runs/synthetic/version_0/checkpoints/last.ckpt", tmp_path, proc)
        step_before = read_checkpoint(last, mmap=True)["global_step"]
        proc.send_signal(signal.SIGTERM)  # what `kill PID` sends
        out, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, out[-3000:]
    assert "fit interrupted by SIGTERM" in out and "best checkpoint (" not in out
    assert read_checkpoint(last, mmap=True)["global_step"] >= step_before
    line = next(ln for ln in out.splitlines() if ln.startswith("resume with: "))
    assert shlex.split(line.removeprefix("resume with: ")) == ["eventtransact", *args, f"--ckpt_path={last.resolve()}"]
    assert f"(from the folder {tmp_path})" in out


def test_a_dry_run_writes_nothing_and_the_cli_prints_no_noise(tmp_path, synthetic_config, tiny_overrides):
    outer = tmp_path / "outer"
    cwd = outer / "cwd"
    cwd.mkdir(parents=True)
    args = ["fit", "--config", str(synthetic_config), *tiny_overrides(tmp_path), "--trainer.fast_dev_run=true"]
    proc = subprocess.run([sys.executable, "-m", "eventtransact", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert list(cwd.iterdir()) == [] and list(outer.iterdir()) == [cwd]  # no checkpoints/, no LATEST
    assert not (tmp_path / "runs").exists()
    assert "dry run (fast_dev_run)" in proc.stdout and "best checkpoint" not in proc.stdout
    text = proc.stdout + proc.stderr
    for noise in ("LightningCLI's args parameter", "litlogger", "LeafSpec"):
        assert noise not in text, noise
