"""Hostile configs (the trust model of docs/trust.md): a callable outside the trusted namespaces, a section that
names a private file, sizes that would hang or exhaust memory. Each is one line, exit 2, naming the key and value,
and nothing is called, read or started."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from jsonargparse import Namespace

from eventtransact.cli import main as cli_main
from eventtransact.commands import trust

REPO = Path(__file__).resolve().parents[2]
SYNTHETIC = str(REPO / "configs" / "synthetic.yaml")
SECRET = "SECRETHASH-5f3a9"


@pytest.fixture
def shadow(tmp_path) -> Path:
    """A private file in the layout of /etc/shadow (one line, no YAML mapping)."""
    path = tmp_path / "shadow"
    path.write_text(f"root:{SECRET}:19000:0:99999:7:::\n")
    return path


def _err(capsys) -> str:
    out = capsys.readouterr()
    return out.err + out.out


# -- callables ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value, named", [
    (__import__("faulthandler")._sigsegv, "faulthandler._sigsegv"),
    (os.system, "system"),
    (__import__("subprocess").Popen, "subprocess.Popen"),
    (__import__("torch").hub.load, "torch.hub.load"),
])
def test_a_callable_outside_the_trusted_namespaces_is_refused(value, named):
    config = Namespace(model=Namespace(scheduler=Namespace(class_path="torch.optim.lr_scheduler.LambdaLR",
                                                           init_args=Namespace(lr_lambda=value))))
    with pytest.raises(ValueError, match="outside the namespaces a config may call") as err:
        trust.check_callables(config)
    assert "model.scheduler.init_args.lr_lambda" in str(err.value) and named in str(err.value)


@pytest.mark.parametrize("class_path", ["os.system", "builtins.eval", "torch.utils.cpp_extension.load"])
def test_a_class_path_outside_the_trusted_namespaces_is_refused(class_path):
    with pytest.raises(ValueError, match=class_path.replace(".", r"\.")):
        trust.check_callables({"trainer": {"logger": {"class_path": class_path}}})


def test_the_project_torch_and_lightning_callables_are_trusted():
    import torch

    from eventtransact.training.module import default_optimizer

    config = Namespace(optimizer=default_optimizer, act=torch.nn.functional.relu,
                       logger={"class_path": "lightning.pytorch.loggers.CSVLogger"},
                       model={"class_path": "eventtransact.models.VTN"}, name="vit_base_patch16_224.augreg_in21k")
    assert trust.untrusted_callables(config) == []


def test_tonic_event_transforms_are_trusted_and_other_tonic_modules_are_not():
    ok = {"data": {"init_args": {"event_transform": {"class_path": "tonic.transforms.Denoise"}}}}
    assert trust.untrusted_callables(ok) == []
    bad = {"data": {"init_args": {"event_transform": {"class_path": "tonic.download_utils.download_url"}}}}
    assert trust.untrusted_callables(bad) == [("data.init_args.event_transform.class_path",
                                                "tonic.download_utils.download_url")]


def test_lr_lambda_faulthandler_sigsegv_is_refused_before_it_can_run(tmp_path):
    """Parsed, it is a function object; instantiated, LambdaLR would call it and the process would segfault."""
    scheduler = ('--model.scheduler={"class_path": "torch.optim.lr_scheduler.LambdaLR", '
                 '"init_args": {"lr_lambda": "faulthandler._sigsegv"}}')
    proc = subprocess.run([sys.executable, "-m", "eventtransact", "fit", "--config", SYNTHETIC, scheduler,
                           f"--trainer.logger.init_args.save_dir={tmp_path}"], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-1500:])
    lines = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "lr_lambda" in lines[0] and "faulthandler._sigsegv" in lines[0], proc.stderr
    assert not list(tmp_path.rglob("*.ckpt"))


def test_lr_lambda_os_system_is_refused(tmp_path, capsys):
    scheduler = ('--model.scheduler={"class_path": "torch.optim.lr_scheduler.LambdaLR", '
                 '"init_args": {"lr_lambda": "os.system"}}')
    assert cli_main(["fit", "--config", SYNTHETIC, scheduler, f"--trainer.logger.init_args.save_dir={tmp_path}"]) == 2
    err = _err(capsys)
    assert "lr_lambda" in err and "system" in err and "outside the namespaces" in err


# -- a section naming a private file -----------------------------------------------------------------------


@pytest.mark.parametrize("command", ["fit", "validate"])
def test_data_given_as_a_private_file_is_not_read_or_echoed(shadow, tmp_path, capsys, command):
    assert cli_main([command, "--config", SYNTHETIC, "--data", str(shadow)]) == 2
    err = _err(capsys)
    assert SECRET not in err and str(shadow) in err and "not a YAML or JSON file" in err, err


def test_a_yaml_section_naming_a_private_file_is_not_read_or_echoed(shadow, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"data: {shadow}\n")
    assert cli_main(["fit", "--config", SYNTHETIC, "--config", str(cfg)]) == 2
    err = _err(capsys)
    assert SECRET not in err and str(cfg) in err and "data:" in err, err


def test_a_relative_private_file_in_a_yaml_section_is_refused_too(shadow, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("model:\n  model: shadow\n")
    assert cli_main(["fit", "--config", SYNTHETIC, "--config", str(cfg)]) == 2
    err = _err(capsys)
    assert SECRET not in err and "model.model" in err, err


def test_the_data_commands_refuse_a_private_file_as_a_config_section(shadow, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"data: {shadow}\n")
    assert cli_main(["show-clip", "--config", str(cfg), "--index", "0"]) == 2
    err = _err(capsys)
    assert SECRET not in err and str(shadow) in err, err


def test_a_private_file_as_the_config_itself_is_not_read(shadow, capsys):
    assert cli_main(["fit", "--config", str(shadow)]) == 2
    err = _err(capsys)
    assert SECRET not in err and str(shadow) in err, err


def test_a_yaml_alias_bomb_does_not_hang_the_check(tmp_path):
    lines = ["a0: &a0 {x: 1}"] + [f"a{i}: &a{i} {{" + ", ".join(f"k{j}: *a{i - 1}" for j in range(10)) + "}"
                                   for i in range(1, 12)]
    cfg = tmp_path / "bomb.yaml"
    cfg.write_text("\n".join(lines) + "\n")
    start = time.monotonic()
    trust.check_sub_configs(["--config", str(cfg)])
    assert time.monotonic() - start < 5


# -- sizes --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("option, named", [
    ("--data.init_args.num_workers=100000", "num_workers must be an integer from 0 to"),
    ("--data.init_args.num_workers=-1", "num_workers"),
    ("--data.init_args.frames.img_size=100000", "img_size must be an integer from 1 to 2048, got 100000"),
    ("--data.init_args.frames.n_frames=10000000", "n_frames must be an integer from 1 to 1024"),
])
def test_sizes_out_of_bounds_are_one_line_before_anything_starts(tmp_path, capsys, option, named):
    start = time.monotonic()
    assert cli_main(["fit", "--config", SYNTHETIC, option, f"--trainer.logger.init_args.save_dir={tmp_path}"]) == 2
    assert named in _err(capsys)
    assert time.monotonic() - start < 60 and not list(tmp_path.rglob("*"))  # no run folder, no workers


def test_a_clip_over_the_value_budget_is_refused(tmp_path, capsys):
    args = ["--data.init_args.frames.img_size=2048", "--data.init_args.frames.n_frames=1024"]
    assert cli_main(["fit", "--config", SYNTHETIC, *args, f"--trainer.logger.init_args.save_dir={tmp_path}"]) == 2
    assert "values, more than the limit" in _err(capsys)


def test_the_data_commands_bound_num_workers(tmp_path, capsys):
    assert cli_main(["show-clip", "--config", SYNTHETIC, "--index", "0", "--data.num_workers=100000"]) == 2
    assert "num_workers must be an integer" in _err(capsys)
