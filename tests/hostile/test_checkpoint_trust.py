"""Hostile checkpoints, round two: NaN/Inf in any tensor type; one loader for every command, Lightning's
included; facts a checkpoint states (sensor, frames, model config) bounded, never reaching the network."""

from __future__ import annotations

import os
import pickle
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from test_checkpoints import _checkpoint, _Payload  # the layout of a checkpoint of `fit`

from eventtransact.training.checkpoint import (
    MAX_CLIP_VALUES,
    CheckpointError,
    check_finite,
    load_trained,
    verify_checkpoint,
)

REPO = Path(__file__).resolve().parents[2]


def _save(tmp_path: Path, ckpt: dict, name: str = "c.ckpt") -> Path:
    path = tmp_path / name
    torch.save(ckpt, path)
    return path


def _first_weight(ckpt: dict) -> str:
    return next(k for k, v in ckpt["state_dict"].items() if v.is_floating_point() and v.numel() > 1)


# -- class 5: NaN/Inf in every tensor type ----------------------------------------------------------------


@pytest.mark.parametrize("dtype", [torch.complex64, torch.complex128])
@pytest.mark.parametrize("part", ["real", "imag"])
def test_nan_in_a_complex_tensor_is_refused(dtype, part):
    value = torch.zeros(5, dtype=dtype)
    value[2] = complex(float("nan"), 0) if part == "real" else complex(0, float("inf"))
    with pytest.raises(CheckpointError, match=r"'z' holds 1 non-finite"):
        check_finite({"z": value}, "f.ckpt")


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_nan_in_every_floating_type_is_refused(dtype):
    value = torch.ones(3, 4, dtype=dtype)
    value[1, 2] = float("-inf")
    with pytest.raises(CheckpointError, match=r"f.ckpt: tensor 'w' holds 1 non-finite"):
        check_finite({"w": value.t()}, "f.ckpt")  # a transposed (non-contiguous) view too


def test_a_complex_nan_checkpoint_is_refused_by_load_trained(tmp_path):
    ckpt = _checkpoint()
    ckpt["state_dict"]["model.extra"] = torch.tensor([complex(float("nan"), 1.0)])
    path = _save(tmp_path, ckpt)
    with pytest.raises(CheckpointError) as err:
        load_trained(path)
    assert str(path) in str(err.value)  # refused as not fitting the model or as NaN, never loaded


def test_a_complex_tensor_in_place_of_a_real_weight_is_refused(tmp_path):
    """NaN in it or not: refused as another dtype (loading would drop the imaginary part, NaN or not)."""
    for bad, named in ((float("nan"), "of another dtype"), (0.0, "of another dtype")):
        ckpt = _checkpoint()
        name = _first_weight(ckpt)
        value = ckpt["state_dict"][name].to(torch.complex64)
        value.view(-1)[0] = complex(bad, 1.0)
        ckpt["state_dict"][name] = value
        path = _save(tmp_path, ckpt)
        with pytest.raises(CheckpointError, match=named) as err:
            load_trained(path)
        assert str(path) in str(err.value) and name.removeprefix("model.") in str(err.value)


def test_verify_checkpoint_looks_at_the_optimizer_state(tmp_path):
    ckpt = _checkpoint()
    ckpt["optimizer_states"] = [{"state": {0: {"exp_avg": torch.tensor([1.0, float("nan")])}}}]
    path = _save(tmp_path, ckpt)
    with pytest.raises(CheckpointError, match=r"optimizer_states\[0\]\.state\.0\.exp_avg' holds 1 non-finite") as e:
        verify_checkpoint(path)
    assert str(path) in str(e.value)


def test_the_trainer_reads_checkpoints_through_the_project_loader(tmp_path):
    """What resume, test, validate and predict call: the strategy's checkpoint I/O."""
    from lightning.pytorch import Trainer

    from eventtransact.commands.trust import SafeCheckpointIO, use_safe_checkpoint_io

    ckpt = _checkpoint()
    ckpt["state_dict"][_first_weight(ckpt)].view(-1)[0] = float("nan")
    nan = _save(tmp_path, ckpt, "nan.ckpt")
    marker = tmp_path / "ran"
    evil = _checkpoint()
    evil["extra"] = _Payload(marker)
    evil_path = _save(tmp_path, evil, "evil.ckpt")
    trainer = Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False, accelerator="cpu")
    use_safe_checkpoint_io(trainer)
    assert isinstance(trainer.strategy.checkpoint_io, SafeCheckpointIO)
    with pytest.raises(CheckpointError, match="non-finite"):
        trainer.strategy.load_checkpoint(nan)
    with pytest.raises(CheckpointError, match="refused to load"):
        trainer.strategy.load_checkpoint(evil_path)
    assert not marker.exists()
    ok = _save(tmp_path, _checkpoint(), "ok.ckpt")
    assert "state_dict" in trainer.strategy.load_checkpoint(ok)


# -- class 5 and 6 through the commands: Lightning's test/validate/predict/fit --------------------------


def _tiny(tmp: Path) -> list[str]:
    keys = [f"root={tmp / 'cache'}", "sensor_size=[32, 32]", "train_per_class=1", "val_per_class=1",
            "test_per_class=1", "num_workers=0", "frames.img_size=32", "frames.n_frames=4", "batch_size=4"]
    return ["--config", str(REPO / "configs" / "synthetic.yaml"), *[f"--data.init_args.{k}" for k in keys],
            f"--trainer.logger.init_args.save_dir={tmp / 'runs'}", "--trainer.enable_progress_bar=false",
            "--trainer.enable_model_summary=false", "--trainer.max_epochs=1"]


def _cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "eventtransact", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"})


@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> tuple[Path, Path]:
    """(folder, best.ckpt) of a one-epoch fit of the tiny synthetic config."""
    tmp = tmp_path_factory.mktemp("fit")
    proc = _cli(["fit", *_tiny(tmp)], tmp, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return tmp, next((tmp / "runs").rglob("best.ckpt"))


@pytest.fixture(scope="module")
def variants(fitted) -> dict[str, Path]:
    """The fitted checkpoint: with a NaN weight, a NaN in a complex tensor, a code payload, and with the allow-listed
    types of a data module made in Python (pathlib root, FrameSpec)."""
    from eventtransact.data.transforms import FrameSpec

    tmp, best = fitted
    base = torch.load(best, weights_only=False)
    out = {}
    nan = {**base, "state_dict": dict(base["state_dict"])}
    name = _first_weight(nan)
    nan["state_dict"][name] = nan["state_dict"][name].clone()
    nan["state_dict"][name].view(-1)[0] = float("nan")
    out["nan"] = tmp / "nan.ckpt"
    torch.save(nan, out["nan"])
    cplx = {**base, "state_dict": {**base["state_dict"], "model.z": torch.tensor([complex(float("nan"), 0.0)])}}
    out["complex"] = tmp / "complex.ckpt"
    torch.save(cplx, out["complex"])
    evil = {**base, "extra": _Payload(tmp / "ran")}
    out["evil"] = tmp / "evil.ckpt"
    torch.save(evil, out["evil"])
    hp = dict(base["datamodule_hyper_parameters"])
    hp["frames"] = FrameSpec(**hp["frames"]) if isinstance(hp["frames"], dict) else hp["frames"]
    hp["root"] = Path(hp["root"])
    out["typed"] = tmp / "typed.ckpt"
    torch.save({**base, "datamodule_hyper_parameters": hp}, out["typed"])
    return out


def _one_line_refusal(proc: subprocess.CompletedProcess, path: Path, match: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    errors = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1 and str(path.name) in errors[0] and match in errors[0], proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "UnpicklingError" not in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("command, variant, match", [
    ("test", "nan", "non-finite"),
    ("test", "evil", "refused to load"),
    ("validate", "complex", "non-finite"),
    ("predict", "nan", "non-finite"),
])
def test_lightning_commands_refuse_a_bad_checkpoint_in_one_line(fitted, variants, command, variant, match):
    tmp, _ = fitted
    proc = _cli([command, *_tiny(tmp), "--ckpt_path", str(variants[variant])], tmp)
    _one_line_refusal(proc, variants[variant], match)
    assert not (tmp / "ran").exists(), "the payload ran"


@pytest.mark.slow
def test_resuming_a_fit_from_a_nan_checkpoint_is_refused_and_writes_nothing(fitted, variants, tmp_path):
    tmp, _ = fitted
    args = _tiny(tmp_path)
    proc = _cli(["fit", *args, "--ckpt_path", str(variants["nan"]), "--trainer.max_epochs=2"], tmp_path)
    _one_line_refusal(proc, variants["nan"], "non-finite")
    assert not list(tmp_path.rglob("*.ckpt")), "the refused resume wrote checkpoints"


@pytest.mark.slow
def test_a_checkpoint_holding_the_allow_listed_types_tests(fitted, variants):
    tmp, _ = fitted
    proc = _cli(["test", *_tiny(tmp), "--ckpt_path", str(variants["typed"])], tmp)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "test/acc" in proc.stdout


# -- class 7: the facts a checkpoint states ---------------------------------------------------------------


def _with(tmp_path: Path, edit) -> Path:
    ckpt = _checkpoint()
    edit(ckpt)
    return _save(tmp_path, ckpt)


def _refused(path: Path, *parts: str) -> str:
    with pytest.raises(CheckpointError) as err:
        load_trained(path)
    text = str(err.value)
    assert str(path) in text and all(p in text for p in parts), text
    assert len(text.splitlines()) == 1
    return text


@pytest.mark.parametrize("sensor, named", [
    ([60000, 60000], "60000x60000"),
    (["128", "128"], "two integers"),
    ("128x128", "two integers"),
    ([128], "two integers"),
    ([0, 128], "0x128"),
    ([True, 128], "two integers"),
])
def test_a_sensor_size_out_of_bounds_or_of_the_wrong_type_is_named(tmp_path, sensor, named):
    def edit(c):
        c["SyntheticGesturesDataModule"]["sensor_size"] = sensor
    _refused(_with(tmp_path, edit), "sensor_size", named)


@pytest.mark.parametrize("field, value, named", [
    ("n_frames", 10_000_000, "n_frames"),
    ("n_frames", 4.0, "n_frames"),
    ("img_size", 100_000, "img_size"),
    ("img_size", "32", "img_size"),
    ("spacing_us", float("inf"), "spacing_us"),
])
def test_frames_out_of_bounds_are_named(tmp_path, field, value, named):
    def edit(c):
        c["datamodule_hyper_parameters"]["frames"][field] = value
    _refused(_with(tmp_path, edit), "frames", named)


def test_a_pickled_frame_spec_is_checked_again(tmp_path):
    """A dataclass unpickled by the safe loader skips ``__post_init__``: its fields are checked anyway."""
    from eventtransact.data.transforms import FrameSpec

    spec = FrameSpec(n_frames=4, spacing_us=1e5, rho_us=5e4, img_size=32)
    object.__setattr__(spec, "n_frames", 10_000_000)
    _refused(_save(tmp_path, _checkpoint(frames=spec)), "n_frames", "1024")


def test_a_clip_over_the_value_budget_is_refused(tmp_path):
    def edit(c):
        c["datamodule_hyper_parameters"]["frames"].update(n_frames=1024, img_size=2048)
    _refused(_with(tmp_path, edit), "frames", f"{MAX_CLIP_VALUES:,}")


def test_a_shape_mismatch_names_the_tensor(tmp_path):
    def edit(c):
        name = _first_weight(c)
        c["state_dict"][name] = torch.zeros(7, 7)
    _refused(_with(tmp_path, edit), "another shape", "file (7, 7)")


def test_a_missing_or_extra_weight_is_named(tmp_path):
    def drop(c):
        del c["state_dict"][_first_weight(c)]
    _refused(_with(tmp_path, drop), "missing from the file")

    def add(c):
        c["state_dict"]["model.surprise"] = torch.zeros(2)
    _refused(_with(tmp_path, add), "not in the model", "surprise")


def test_a_meta_tensor_is_refused(tmp_path):
    def edit(c):
        name = _first_weight(c)
        c["state_dict"][name] = torch.empty(c["state_dict"][name].shape, device="meta")
    _refused(_with(tmp_path, edit), "meta tensor")


def test_a_sparse_tensor_is_refused(tmp_path):
    def edit(c):
        name = _first_weight(c)
        c["state_dict"][name] = c["state_dict"][name].to_sparse()
    _refused(_with(tmp_path, edit), "layout")


@pytest.mark.parametrize("config, named", [
    ([1, 2, 3], "expected a mapping"),
    ("vit", "expected a mapping"),
    ({1: "x"}, "expected a mapping"),
])
def test_a_model_config_that_is_not_a_mapping_is_named(tmp_path, config, named):
    def edit(c):
        c["vtn_config"] = config
    _refused(_with(tmp_path, edit), "vtn_config", named)


def test_a_model_config_naming_an_unknown_class_is_refused(tmp_path):
    def edit(c):
        del c["vtn_config"]
        c["model_config"] = {"class": "os.system"}
    _refused(_with(tmp_path, edit), "model_config", "os.system")


@pytest.fixture
def no_network(monkeypatch):
    """Any attempt to open a connection fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError(f"the network was contacted: {args}")
    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)


@pytest.mark.parametrize("backbone", ["hf-hub:timm/resnet10t.c3_in1k", "local-dir:/tmp", "../x", "a" * 300])
def test_a_hub_or_folder_backbone_is_refused_without_the_network(tmp_path, no_network, backbone):
    def edit(c):
        c["vtn_config"]["backbone"] = backbone
    _refused(_with(tmp_path, edit), "backbone")


def test_pretrained_in_a_checkpoint_never_fetches(tmp_path, no_network):
    def edit(c):
        c["vtn_config"].update(pretrained="hf-hub:timm/resnet10t.c3_in1k", pretrained_path="/etc/passwd")
    trained = load_trained(_with(tmp_path, edit))
    assert trained.model.spatial.load_report is None  # nothing loaded, nothing fetched


@pytest.mark.parametrize("key", ["checkpoint_path", "pretrained_cfg_overlay", "pretrained"])
def test_backbone_kwargs_that_read_or_fetch_weights_are_refused(tmp_path, no_network, key):
    def edit(c):
        c["vtn_config"]["backbone_kwargs"] = {key: "/etc/passwd"}
    _refused(_with(tmp_path, edit), "backbone_kwargs", key)


def test_huge_model_facts_are_refused_before_anything_is_built(tmp_path):
    def edit(c):
        c["vtn_config"]["img_size"] = 10**6
    _refused(_with(tmp_path, edit), "img_size")

    def classes(c):
        c["vtn_config"]["num_classes"] = 10**9
    _refused(_with(tmp_path, classes), "num_classes")


def test_classes_that_are_not_a_list_of_names_are_named(tmp_path):
    def edit(c):
        c["SyntheticGesturesDataModule"]["classes"] = "abc"  # three letters, three "classes"
    _refused(_with(tmp_path, edit), "classes", "'abc'")


def _child(code: str, memory: int = 6 << 30, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``code`` under ``RLIMIT_AS = memory``; it ends by printing its peak resident memory in MiB."""
    prelude = textwrap.dedent(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, ({memory}, {memory}))
        def peak():
            line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
            return int(line.split()[1]) // 1024
    """)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.parametrize("shape", [(4_000_000_000,), (2_000_000, 2_000)])
def test_a_stride_zero_tensor_does_not_make_the_check_allocate(tmp_path, shape):
    """4e9 float32 values over one stored value: 16 GB if the NaN check materialised it."""
    path = tmp_path / "s0.ckpt"
    torch.save({"state_dict": {"model.w": torch.tensor([float("nan")]).expand(*shape)}}, path)
    assert path.stat().st_size < 4096
    r = _child(f"""
        from eventtransact.training.checkpoint import CheckpointError, verify_checkpoint
        try:
            verify_checkpoint({str(path)!r})
            print("loaded")
        except CheckpointError as e:
            print("refused", e)
        print("peak", peak())
    """)
    assert r.returncode == 0, r.stderr[-1500:]
    lines = r.stdout.splitlines()
    assert lines[0].startswith("refused") and "non-finite" in lines[0] and str(path) in lines[0], r.stdout
    assert int(lines[-1].split()[1]) < 1500, lines[-1]


def test_a_stride_zero_weight_is_refused_by_load_trained(tmp_path):
    def edit(c):
        name = _first_weight(c)
        shape = c["state_dict"][name].shape
        c["state_dict"][name] = torch.zeros(1).expand(shape)
    _refused(_with(tmp_path, edit), "expanded view")


def test_a_truncated_checkpoint_is_one_line(tmp_path):
    path = _save(tmp_path, _checkpoint())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="not a readable PyTorch checkpoint") as err:
        load_trained(path)
    assert str(path) in str(err.value)


def test_a_legacy_pickle_with_a_payload_is_refused(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "legacy.ckpt"
    with open(path, "wb") as f:
        pickle.dump({"state_dict": _Payload(marker)}, f)
    with pytest.raises(CheckpointError):
        load_trained(path)
    assert not marker.exists()


@pytest.mark.slow
@pytest.mark.parametrize("option, variant, match", [
    ("model.init_from", "evil", "refused to load"),
    ("model.init_from", "nan", "non-finite"),
    ("model.distill_from", "nan", "non-finite"),
])
def test_a_fit_started_from_a_bad_checkpoint_is_refused_in_one_line(fitted, variants, tmp_path, option, variant, match):
    proc = _cli(["fit", *_tiny(tmp_path), f"--{option}={variants[variant]}"], tmp_path)
    _one_line_refusal(proc, variants[variant], match)
    assert not list(tmp_path.rglob("*.ckpt"))
