"""Shared test fixtures: where the real recordings live, and the tiny synthetic fit used by CLI tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real recordings beside the checkout (tests using it skip when it is absent)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not found at {SHARED_DATA} (the shared data folder beside the checkout)")
    return SHARED_DATA


@pytest.fixture(autouse=True)
def _isolated_user_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """``cache_dir: auto`` is the user cache folder: point it at a temporary one in every test."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.getbasetemp() / "xdg_cache"))


def _tiny_data(tmp: Path, prefix: str) -> list[str]:
    """configs/synthetic.yaml's data module shrunk to 7 recordings of 32x32 per split (under ``tmp``), as
    ``PREFIX<key>=<value>`` options (``--data.init_args.`` for LightningCLI, ``--data.`` for the commands)."""
    keys = [f"root={tmp / 'cache'}", "sensor_size=[32, 32]", "train_per_class=1", "val_per_class=1",
            "test_per_class=1", "num_workers=0", "frames.img_size=32", "frames.n_frames=4"]
    return [prefix + k for k in keys]


def _tiny_overrides(tmp: Path) -> list[str]:
    """Shrink configs/synthetic.yaml so a run takes seconds (recordings and runs under ``tmp``)."""
    return [
        *_tiny_data(tmp, "--data.init_args."),
        "--data.init_args.batch_size=4",
        f"--trainer.logger.init_args.save_dir={tmp / 'runs'}",
        "--trainer.enable_progress_bar=false",
        "--trainer.enable_model_summary=false",
    ]


def _tiny_data_options(tmp: Path) -> list[str]:
    """The commands' ``--data.*`` options of the tiny data module, with 600 ms recordings."""
    return [*_tiny_data(tmp, "--data."), "--data.duration_us=600000"]


@pytest.fixture(scope="session")
def synthetic_config() -> Path:
    """configs/synthetic.yaml, the config the CLI tests fit (shrunk by :func:`tiny_overrides`)."""
    return REPO / "configs" / "synthetic.yaml"


@pytest.fixture(scope="session")
def tiny_overrides() -> Callable[[Path], list[str]]:
    """``tiny_overrides(tmp)``: the command-line overrides that shrink configs/synthetic.yaml to a run of
    seconds, with its recordings and run folders under ``tmp``."""
    return _tiny_overrides


@pytest.fixture(scope="session")
def tiny_data() -> Callable[[Path], list[str]]:
    """``tiny_data(tmp)``: the ``--data.*`` options (for ``show``, ``show-clip``, ...) of the tiny synthetic
    data module, recordings of 600 ms under ``tmp``."""
    return _tiny_data_options
