"""Live sources of `eventtransact stream`: a dv-processing NetworkWriter on 127.0.0.1 (a child process started here)
serves a real recording from ../shared/data packet by packet; the decisions from the network equal those from the
file; a writer much faster than the model gives bounded memory and a skipped count; a missing server, a server that
goes away, a stream that stops, Ctrl-C/SIGTERM, hostile packets and garbage each end as stated; the camera path says
that no camera is attached. The view: the written video against the frames the model saw; the window under a virtual
display where one is installed.

Run this file as a script to serve (the tests start it): ``python tests/test_live.py serve PORT MODE ...``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT.parent / "shared" / "data" / "dvs128_human_actions" / "alex_walking_again.aedat"  # 6.9 s, 19k events
BUSY = ROOT.parent / "shared" / "data" / "dvs128_human_actions" / "alex_walking_for_10secs.aedat"  # 8 s, 125k events


# --------------------------------------------------------------------------------------------------
# the server (a child process)


def serve(argv: list[str]) -> None:
    """``PORT END EVENTS.npy W H SPEED GO_FILE [HOSTILE]``: serve the events of EVENTS.npy as a DV network event stream,
    in packets of 10 ms of stream time, SPEED times real time (0: as fast as possible), once a client stays connected
    and GO_FILE exists ('-': no file); then, by END: ``close`` exits (the server goes away), ``hold`` keeps the
    connection without sending (the stream stops). HOSTILE (``outside``, ``back``, ``future``, ``huge``): one hostile
    packet after a second of stream, then the rest."""
    import dv_processing as dv

    port, end_mode, path, w, h = int(argv[0]), argv[1], argv[2], int(argv[3]), int(argv[4])
    speed, go = float(argv[5]), (None if argv[6] == "-" else Path(argv[6]))
    mode = argv[7] if len(argv) > 7 else ""
    events = np.load(path)
    writer = dv.io.NetworkWriter("127.0.0.1", port, dv.io.Stream.EventStream(0, "events", "TestServer", (w, h)))
    print("up", flush=True)
    deadline = time.monotonic() + 60
    since = None  # a client that stays connected (not the command's brief check for a DV header)
    while time.monotonic() < deadline:
        if writer.getClientCount() == 0:
            since = None
        elif since is None:
            since = time.monotonic()
        if since is not None and time.monotonic() - since > 0.2 and (go is None or go.exists()):
            break
        time.sleep(0.005)
    t = events["t"]
    edges = np.arange(int(t[0]) // 10_000 * 10_000, int(t[-1]) + 10_001, 10_000)
    cuts = np.searchsorted(t, edges)
    wall0, t0 = time.perf_counter(), float(edges[0])
    sent_hostile = False
    for a, b, end in zip(cuts[:-1], cuts[1:], edges[1:], strict=True):
        packet = events[a:b]
        if mode in ("outside", "back", "future", "huge") and not sent_hostile and end - t0 > 1_000_000:
            sent_hostile = True
            bad = dv.EventStore()
            last = int(t[a - 1]) if a else int(t[0])
            if mode == "outside":
                bad.push_back(last + 1, w + 5, 0, True)
            elif mode == "back":
                bad.push_back(max(0, last - 500_000), 0, 0, True)
            elif mode == "future":
                bad.push_back(last + (1 << 60), 0, 0, True)
            else:  # more events than the reader's --max-packet-events (the test sets it low)
                for i in range(5_000):
                    bad.push_back(last + 1 + i // 100, i % w, (i // w) % h, bool(i % 2))
            writer.writeEvents(bad)
            packet = packet[packet["t"] > (last + 5_000 if mode == "huge" else last)]
        if packet.shape[0]:
            store = dv.EventStore()
            for x, y, tt, p in zip(packet["x"].tolist(), packet["y"].tolist(), packet["t"].tolist(),
                                   packet["p"].tolist(), strict=True):
                store.push_back(tt, x, y, bool(p))
            writer.writeEvents(store)
        if speed > 0:
            wait = wall0 + (end - t0) / 1e6 / speed - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
    while writer.getQueuedPacketCount() and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(0.2)
    print("sent", flush=True)
    if end_mode == "hold":
        time.sleep(60)
    os._exit(0)  # the server goes away


def raw_server(argv: list[str]) -> None:
    """``PORT MODE``: a TCP server that is not a DV server: ``garbage`` sends random bytes, ``silent`` nothing,
    ``header-then-garbage`` a real DV stream header (from HEADER.bin, argv[2]) then random bytes."""
    port, mode = int(argv[0]), argv[1]
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(4)
    print("up", flush=True)
    rng = np.random.default_rng(0)
    while True:
        conn, _ = srv.accept()
        try:
            if mode == "header-then-garbage":
                conn.sendall(Path(argv[2]).read_bytes())
                time.sleep(0.3)
            if mode in ("garbage", "header-then-garbage"):
                for _ in range(200):
                    conn.sendall(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
                    time.sleep(0.005)
            else:
                time.sleep(30)
        except OSError:
            pass
        finally:
            conn.close()


if __name__ == "__main__":  # pragma: no cover - the child processes
    {"serve": serve, "raw": raw_server}[sys.argv[1]](sys.argv[2:])
    sys.exit(0)


# --------------------------------------------------------------------------------------------------
# fixtures

dv = pytest.importorskip("dv_processing", reason="the live extra (dv-processing) is not installed")

import torch  # noqa: E402

from eventtransact.events import read_events  # noqa: E402

torch.set_num_threads(1)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, __file__, *args], stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "up"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)


@pytest.fixture
def servers():
    started: list[Server] = []

    def start(*args: str) -> Server:
        started.append(Server(*map(str, args)))
        return started[-1]

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="module")
def real(tmp_path_factory) -> dict:
    if not RECORDING.is_file():
        pytest.skip(f"real recordings not found at {RECORDING.parent} (the shared data folder beside the checkout)")
    tmp = tmp_path_factory.mktemp("live")
    out = {}
    for name, path in (("walk", RECORDING), ("busy", BUSY)):
        stream = read_events(path)
        np.save(tmp / f"{name}.npy", stream.events)
        out[name] = (tmp / f"{name}.npy", stream.sensor_size)
    return out


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A real checkpoint of the synthetic config (32x32 sensor), one training step of a tiny model."""
    from eventtransact.commands.lightning import run_lightning_cli

    tmp = tmp_path_factory.mktemp("ckpt")
    cli = run_lightning_cli([
        "fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), f"--data.init_args.root={tmp / 'cache'}",
        "--data.init_args.sensor_size=[32, 32]", "--data.init_args.train_per_class=1",
        "--data.init_args.val_per_class=1", "--data.init_args.test_per_class=1",
        "--data.init_args.batch_size=4", "--data.init_args.num_workers=0",
        "--data.init_args.frames.img_size=32", "--data.init_args.frames.n_frames=4",
        "--data.init_args.frames.spacing_us=100000", "--data.init_args.frames.rho_us=50000",
        "--model.model.init_args.backbone=vit_tiny_patch16_224",
        "--model.model.init_args.backbone_kwargs={patch_size: 8, depth: 1}",
        f"--trainer.logger.init_args.save_dir={tmp / 'runs'}", "--trainer.max_epochs=1",
        "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1",
        "--trainer.enable_progress_bar=false", "--trainer.enable_model_summary=false",
    ])
    return Path(cli.trainer.checkpoint_callback.last_model_path)


@pytest.fixture
def go_when_ready(tmp_path, monkeypatch) -> Path:
    """A file created once the command's live source has started taking events (after the model's warm-up), for the
    server to wait on."""
    from eventtransact.streaming import live

    go = tmp_path / "go"
    original = live._DVSource.start

    def start(self, *args, **kwargs):
        original(self, *args, **kwargs)
        go.touch()

    monkeypatch.setattr(live._DVSource, "start", start)
    return go


def stream(argv: list[str]) -> int:
    from eventtransact.cli import main

    return main(["stream", *argv])


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


# --------------------------------------------------------------------------------------------------
# the network source


def test_network_decisions_equal_file_decisions(checkpoint, real, servers, go_when_ready, tmp_path, capsys):
    npy, (w, h) = real["walk"]
    port = free_port()
    servers("serve", port, "close", npy, w, h, 2.0, go_when_ready)  # twice real time: 3.5 s
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--output",
                 str(tmp_path / "net.jsonl"), "--hop-ms", "200", "--backend", "torch",
                 "--summary-json", str(tmp_path / "net.json")])
    err = capsys.readouterr().err
    assert rc == 3, err  # the server went away: the stated exit status, after the summary
    assert "summary:" in err and "ended the stream" in err and "exit status 3" in err
    assert f"the stream's sensor is {w}x{h}" in err  # the size comes from the stream
    rc = stream(["--ckpt_path", str(checkpoint), "--input", str(RECORDING), "--output", str(tmp_path / "file.jsonl"),
                 "--hop-ms", "200", "--backend", "torch"])
    assert rc == 0
    net, file = lines(tmp_path / "net.jsonl"), lines(tmp_path / "file.jsonl")
    assert len(file) > 20 and all(d["skipped"] == 0 for d in net)
    assert [d["t_us"] for d in net] == [d["t_us"] for d in file]
    assert [d["label"] for d in net] == [d["label"] for d in file]
    assert [d["events"] for d in net] == [d["events"] for d in file]
    diff = max(abs(a["probs"][c] - b["probs"][c]) for a, b in zip(net, file, strict=True) for c in a["probs"])
    assert diff < 1e-5
    lags = [d["lag_ms"] for d in net if d["lag_ms"] is not None]
    assert len(lags) >= len(net) - 2 and all(0 <= x < 5_000 for x in lags)  # from each packet's arrival
    summary = json.loads((tmp_path / "net.json").read_text())
    assert summary["live"]["exit_code"] == 3 and summary["live"]["packets"] > 100 and summary["skipped"] == 0


def test_a_fast_writer_gives_bounded_memory_and_skips(checkpoint, real, servers, go_when_ready, tmp_path, capsys):
    npy, (w, h) = real["busy"]
    port = free_port()
    servers("serve", port, "close", npy, w, h, 0, go_when_ready)  # as fast as it can: 8 s of stream in a fraction of that
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--output",
                 str(tmp_path / "out.jsonl"), "--hop-ms", "100", "--no-cache", "--backend", "torch",
                 "--max-backlog-events", "20000", "--summary-json", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 3, err
    summary = json.loads((tmp_path / "s.json").read_text())
    live = summary["live"]
    assert summary["skipped"] > 0 and "skipped to keep up" in err
    assert summary["decisions"] + summary["skipped"] >= 40  # the stream's hops: made or skipped, none queued
    assert live["max_backlog_events"] <= 20000 + 5000 or live["dropped_events"] > 0
    assert live["buffer_capacity"] <= 1 << 17  # the recogniser's buffer stayed small
    out = lines(tmp_path / "out.jsonl")
    assert sum(d["skipped"] for d in out) == summary["skipped"]


def test_no_server_is_one_line_and_exit_2(checkpoint, capsys):
    port = free_port()
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert rc == 2 and f"no DV event stream server at dv://127.0.0.1:{port}" in err
    assert len(err.strip().splitlines()) <= 2  # the line, and the --traceback hint
    rc = stream(["--ckpt_path", str(checkpoint), "--input", "dv://nohostport"])
    assert rc == 2 and "expected dv://HOST:PORT" in capsys.readouterr().err
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--realtime"])
    assert rc == 2 and "own clock" in capsys.readouterr().err


@pytest.mark.parametrize("mode,expected", [("garbage", "does not speak the DV network protocol"),
                                           ("silent", "sent no DV stream header within 1 s")])
def test_a_server_that_is_not_dv_is_exit_2(checkpoint, servers, capsys, mode, expected):
    port = free_port()
    servers("raw", port, mode)
    t0 = time.monotonic()
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--connect-timeout", "1"])
    assert rc == 2 and expected in capsys.readouterr().err and time.monotonic() - t0 < 20


def _dv_header(real, servers) -> bytes:
    """The first bytes a real NetworkWriter sends (its stream header), read with a plain socket."""
    npy, (w, h) = real["walk"]
    port = free_port()
    server = servers("serve", port, "hold", npy, w, h, 1.0, "/nonexistent/go")
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        size = int.from_bytes(sock.recv(4, socket.MSG_WAITALL), "little")
        head = size.to_bytes(4, "little") + sock.recv(size, socket.MSG_WAITALL)
    server.stop()
    return head


def test_garbage_after_a_valid_header_ends_clearly(checkpoint, real, servers, tmp_path, capsys):
    (tmp_path / "header.bin").write_bytes(_dv_header(real, servers))
    port = free_port()
    servers("raw", port, "header-then-garbage", tmp_path / "header.bin")
    t0 = time.monotonic()
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--idle-timeout", "3",
                 "--output", str(tmp_path / "o.jsonl")])
    err = capsys.readouterr().err
    assert rc == 4, err  # dv-processing's reader aborts its process on it: the run ends clearly, this process lives
    assert "the reader process died on the stream" in err and "summary:" in err and time.monotonic() - t0 < 60


def test_a_stream_that_stops_ends_after_the_idle_timeout(checkpoint, real, servers, go_when_ready, tmp_path, capsys):
    npy, (w, h) = real["walk"]
    port = free_port()
    servers("serve", port, "hold", npy, w, h, 8.0, go_when_ready)
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--idle-timeout", "1.5",
                 "--output", str(tmp_path / "o.jsonl")])
    err = capsys.readouterr().err
    assert rc == 3 and "no events from" in err and "for 1.5 s (the stream stopped)" in err and "summary:" in err
    assert len(lines(tmp_path / "o.jsonl")) > 5


def test_reconnect_retries_and_says_so(checkpoint, real, servers, tmp_path, capsys):
    npy, (w, h) = real["walk"]
    port = free_port()
    first = servers("serve", port, "close", npy, w, h, 20.0, "-")
    state: dict = {}

    def later() -> None:  # the server comes back, then the user stops the run
        first.proc.wait(60)
        time.sleep(1.0)
        state["second"] = Server("serve", str(port), "close", str(npy), str(w), str(h), "20", "-")
        time.sleep(3.0)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=later, daemon=True)
    thread.start()
    try:
        rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--reconnect", "0.5",
                     "--output", str(tmp_path / "o.jsonl"), "--summary-json", str(tmp_path / "s.json")])
    finally:
        thread.join(30)
        if "second" in state:
            state["second"].stop()
    err = capsys.readouterr().err
    assert "reconnecting every 0.5 s (--reconnect)" in err and "reconnected to" in err
    assert rc == 143 and "terminated (SIGTERM)" in err and "summary:" in err  # SIGTERM: the summary, then 143
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["live"]["reconnects"] >= 1 and summary["segments"] >= 2


def test_ctrl_c_ends_cleanly_with_the_summary(checkpoint, real, servers, tmp_path, capsys, monkeypatch):
    from eventtransact.streaming import live

    npy, (w, h) = real["walk"]
    port = free_port()
    servers("serve", port, "hold", npy, w, h, 1.0, "-")
    before = signal.getsignal(signal.SIGINT)
    original = live._DVSource.start

    def start(self, *args, **kwargs):  # Ctrl-C 2 s into the stream
        original(self, *args, **kwargs)
        threading.Timer(2.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()

    monkeypatch.setattr(live._DVSource, "start", start)
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--output",
                 str(tmp_path / "o.jsonl"), "--summary-json", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted (SIGINT)" in err and "summary:" in err
    assert json.loads((tmp_path / "s.json").read_text())["live"]["ended"] == "interrupted (SIGINT)"
    assert signal.getsignal(signal.SIGINT) is before  # the handlers are restored


@pytest.mark.parametrize("mode,message", [("outside", "outside the 128x128 sensor"),
                                          ("back", "is earlier than"),
                                          ("future", "outside 0 .. 2**53 us"),
                                          ("huge", "more than --max-packet-events 1,000")])
@pytest.mark.parametrize("on_gap", ["error", "reset"])
def test_hostile_packets_end_clearly_or_follow_on_gap(checkpoint, real, servers, tmp_path, capsys, mode, message,
                                                      on_gap):
    npy, (w, h) = real["walk"]
    port = free_port()
    servers("serve", port, "close" if on_gap == "reset" else "hold", npy, w, h, 8.0, "-", mode)
    rc = stream(["--ckpt_path", str(checkpoint), "--input", f"dv://127.0.0.1:{port}", "--on-gap", on_gap,
                 "--max-packet-events", "1000", "--output", str(tmp_path / "o.jsonl"),
                 "--summary-json", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    live = json.loads((tmp_path / "s.json").read_text())["live"]
    assert "summary:" in err, err
    if on_gap == "error":
        assert rc == 4 and message in err and "broke the stream" in err and live["exit_code"] == 4
    else:  # dropped (time going back: cut by the recogniser itself), a new segment, and the stream goes on to its end
        assert rc == 3, err
        if mode != "back":
            assert message in err and "dropped, a new segment starts" in err and live["bad_packets"] == 1
        summary = json.loads((tmp_path / "s.json").read_text())
        assert summary["segments"] >= 2 and summary["decisions"] > 5


def test_a_packet_of_1e8_events_is_refused_before_it_is_converted():
    """A reader whose packet states 10**8 events: reported by its size, never turned into an array (the network
    tests above send one over the limit through a real writer)."""
    from eventtransact.streaming.live import pump

    class Store:
        def __init__(self, n: int) -> None:
            self.n = n

        def size(self) -> int:
            return self.n

        def numpy(self):
            if self.n > 10:
                raise AssertionError("a packet over the limit was converted")
            return np.zeros(self.n, dtype=[("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "i1")])

    class Reader:
        def __init__(self) -> None:
            self.stores = [Store(10**8), Store(3)]

        def getNextEventBatch(self):
            return self.stores.pop(0) if self.stores else None

        def isRunning(self) -> bool:
            return bool(self.stores)

    sent: list = []
    pump(Reader(), sent.append, max_packet_events=10_000_000)
    assert [m[0] for m in sent] == ["too_big", "events", "ended"] and sent[0][1] == 10**8
    assert sent[1][1].dtype.names == ("x", "y", "t", "p") and sent[1][1].shape == (3,)


def test_camera_path_without_a_camera(checkpoint, capsys):
    if list(dv.io.camera.discover()):
        pytest.skip("a camera is attached here")
    rc = stream(["--ckpt_path", str(checkpoint), "--input", "camera"])
    err = capsys.readouterr().err
    assert rc == 2 and "no camera attached" in err and len(err.strip().splitlines()) <= 2
    rc = stream(["--ckpt_path", str(checkpoint), "--input", "camera:DVXplorer_DXA00093"])
    assert rc == 2 and "no camera attached" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------------
# the view


def test_video_is_the_frames_the_model_saw(checkpoint, real, tmp_path, capsys):
    cv2 = pytest.importorskip("cv2", reason="the video extra (OpenCV) is not installed")
    from eventtransact.streaming import view as view_mod

    seen: list = []
    original = view_mod.FrameView.show

    def show(self, decisions):  # the frames the model saw, per decision, as the view takes them
        seen.extend((d, self.frame_of(d).clone()) for d in decisions)
        return original(self, decisions)

    view_mod.FrameView.show = show
    try:
        rc = stream(["--ckpt_path", str(checkpoint), "--input", str(RECORDING), "--output", str(tmp_path / "o.jsonl"),
                     "--hop-ms", "200", "--backend", "torch", "--video", str(tmp_path / "out.mp4")])
    finally:
        view_mod.FrameView.show = original
    err = capsys.readouterr().err
    assert rc == 0 and "pictures written to" in err
    decisions = lines(tmp_path / "o.jsonl")
    cap = cv2.VideoCapture(str(tmp_path / "out.mp4"))
    frames = []
    while True:
        ok, picture = cap.read()
        if not ok:
            break
        frames.append(picture)
    assert len(frames) == len(decisions) == len(seen) > 20  # one picture per decision
    assert abs(cap.get(cv2.CAP_PROP_FPS) - 5.0) < 0.01  # a hop of 200 ms: the video plays at stream speed
    scale = 384 // 32
    assert frames[0].shape == (view_mod.BANNER_PX + 32 * scale, 32 * scale, 3)
    for i in (3, len(frames) // 2, len(frames) - 1):
        d, x = seen[i]
        assert d.t_us == decisions[i]["t_us"]
        want = view_mod.render_decision(x, d, scale=scale)
        got = frames[i].astype(np.float64)
        assert np.abs(view_mod.picture_region(got) - view_mod.picture_region(want)).mean() < 6  # mp4 rounding only
        # and the pixels follow the model's frame: events where the model saw them, background elsewhere
        occupied = (x.abs().sum(0) > 0).numpy()
        region = view_mod.picture_region(got).reshape(32, scale, 32, scale, 3).mean((1, 3))
        grey = np.abs(region - 127.5).sum(-1)
        if occupied.any() and not occupied.all():
            assert grey[occupied].mean() > grey[~occupied].mean() + 20
        other = seen[(i + len(seen) // 3) % len(seen)][1]
        if not torch.equal(other, x):
            far = view_mod.render_decision(other, d, scale=scale)
            assert (np.abs(view_mod.picture_region(got) - view_mod.picture_region(far)).mean()
                    > np.abs(view_mod.picture_region(got) - view_mod.picture_region(want)).mean())


def test_view_without_window_support_says_what_to_install(checkpoint, capsys):
    cv2 = pytest.importorskip("cv2", reason="the video extra (OpenCV) is not installed")
    import re

    if not re.search(r"GUI:\s+NONE", cv2.getBuildInformation()) and os.environ.get("DISPLAY"):
        pytest.skip("this OpenCV can open windows and a display is set")
    rc = stream(["--ckpt_path", str(checkpoint), "--input", str(RECORDING), "--view"])
    err = capsys.readouterr().err
    assert rc == 2 and ("pip install opencv-python" in err or "no display" in err) and len(err.splitlines()) <= 2
    rc = stream(["--ckpt_path", str(checkpoint), "--input", str(RECORDING), "--video", "out.gif"])
    assert rc == 2 and "expected a file ending in .mp4 or .avi" in capsys.readouterr().err


def test_window_under_a_virtual_display(checkpoint, tmp_path):
    cv2 = pytest.importorskip("cv2", reason="the video extra (OpenCV) is not installed")
    import re

    if shutil.which("Xvfb") is None:
        pytest.skip("no virtual display here (Xvfb is not installed: apt-get install xvfb)")
    if re.search(r"GUI:\s+NONE", cv2.getBuildInformation()):
        pytest.skip("this OpenCV has no window support (opencv-python-headless); pip install opencv-python")
    display = ":97"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "800x600x24"], stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        proc = subprocess.run([sys.executable, "-m", "eventtransact", "stream", "--ckpt_path", str(checkpoint),
                               "--input", str(RECORDING), "--view", "--hop-ms", "200", "--output",
                               str(tmp_path / "o.jsonl")], env={**os.environ, "DISPLAY": display},
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert len(lines(tmp_path / "o.jsonl")) > 20
    finally:
        xvfb.kill()
        xvfb.wait(10)
