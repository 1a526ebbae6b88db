"""Hostile mirrors, served on 127.0.0.1 by the test (never the internet): one that streams without end, one that
announces a huge file, one that sends a byte at a time, and a disk without room. Each download stops at the
expected size or the deadline with a one-line error naming the URL, and writes nothing beyond its cap."""

from __future__ import annotations

import hashlib
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from eventtransact.cli import main as cli_main
from eventtransact.data import download as dl

BODY = bytes(range(256)) * 64  # 16 KiB


class Mirror:
    """``mode``: ``ok``, ``endless`` (no length, bytes for ever), ``huge`` (announces 1 TB), ``drip`` (one byte
    every ``drip_s``), ``silent`` (headers, then nothing)."""

    def __init__(self, mode: str, drip_s: float = 0.2) -> None:
        self.mode, self.drip_s, self.sent = mode, drip_s, 0
        self.stop = threading.Event()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "application/gzip")
                if outer.mode == "ok":
                    self.send_header("Content-Length", str(len(BODY)))
                elif outer.mode == "huge":
                    self.send_header("Content-Length", str(10**12))
                elif outer.mode in ("drip", "silent"):
                    self.send_header("Content-Length", str(len(BODY)))
                self.end_headers()
                try:
                    if outer.mode == "ok":
                        self.wfile.write(BODY)
                    elif outer.mode in ("endless", "huge"):
                        while not outer.stop.is_set() and outer.sent < 1 << 30:
                            self.wfile.write(BODY)
                            outer.sent += len(BODY)
                    elif outer.mode == "drip":
                        for b in BODY:
                            if outer.stop.is_set():
                                break
                            self.wfile.write(bytes([b]))
                            self.wfile.flush()
                            outer.sent += 1
                            time.sleep(outer.drip_s)
                    else:
                        outer.stop.wait(30)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def mirror(request):
    made: list[Mirror] = []

    def make(mode: str, **kw) -> Mirror:
        made.append(Mirror(mode, **kw))
        return made[-1]

    yield make
    for m in made:
        m.close()


MD5 = hashlib.md5(BODY).hexdigest()


def test_an_endless_stream_stops_at_the_expected_size(mirror, tmp_path):
    m = mirror("endless")
    dest = tmp_path / "a.tar.gz"
    start = time.monotonic()
    with pytest.raises(dl.DownloadError, match=r"more than the 1000000 bytes expected of a\.tar\.gz") as err:
        dl.fetch(f"{m.url}/a.tar.gz", dest, MD5, max_bytes=1_000_000, progress=False, retries=0)
    assert m.url in str(err.value) and len(str(err.value).splitlines()) == 1
    assert time.monotonic() - start < 20
    assert not dest.exists() and not (tmp_path / "a.tar.gz.part").exists()  # nothing beyond the cap stays


def test_an_announced_size_over_the_cap_downloads_nothing(mirror, tmp_path):
    m = mirror("huge")
    with pytest.raises(dl.DownloadError, match=r"announces 1000000000000 bytes, more than the 1000000") as err:
        dl.fetch(f"{m.url}/a.tar.gz", tmp_path / "a.tar.gz", MD5, max_bytes=1_000_000, progress=False, retries=0)
    assert m.url in str(err.value)
    part = tmp_path / "a.tar.gz.part"
    assert not part.exists() or part.stat().st_size == 0


def test_a_byte_at_a_time_ends_at_the_deadline_and_keeps_the_part(mirror, tmp_path):
    m = mirror("drip", drip_s=0.2)
    start = time.monotonic()
    with pytest.raises(dl.DownloadError, match="deadline") as err:
        dl.fetch(f"{m.url}/a.tar.gz", tmp_path / "a.tar.gz", MD5, deadline_s=2.0, timeout=1.0, progress=False)
    took = time.monotonic() - start
    assert took < 6, took  # the deadline, not a per-read timeout that each byte resets
    assert m.url in str(err.value) and "resume" in str(err.value)


def test_a_silent_server_is_retried_only_until_the_deadline(mirror, tmp_path, monkeypatch):
    m = mirror("silent")
    start = time.monotonic()
    with pytest.raises(dl.DownloadError):
        dl.fetch(f"{m.url}/a.tar.gz", tmp_path / "a.tar.gz", MD5, deadline_s=3.0, timeout=1.0, retries=50,
                 progress=False)
    assert time.monotonic() - start < 10


def test_a_disk_without_room_is_refused_before_downloading(mirror, tmp_path, monkeypatch):
    m = mirror("ok")
    real = dl.shutil.disk_usage

    def small(path):
        usage = real(path)
        return type(usage)(usage.total, usage.total - 1000, 1000)

    monkeypatch.setattr(dl.shutil, "disk_usage", small)
    with pytest.raises(dl.DownloadError, match=r"GB free, the download needs") as err:
        dl.fetch(f"{m.url}/a.tar.gz", tmp_path / "a.tar.gz", MD5, progress=False, retries=0)
    assert str(tmp_path) in str(err.value)
    assert m.sent == 0 and not (tmp_path / "a.tar.gz").exists()


def test_a_good_mirror_still_downloads(mirror, tmp_path):
    m = mirror("ok")
    dest = dl.fetch(f"{m.url}/a.tar.gz", tmp_path / "a.tar.gz", MD5, max_bytes=len(BODY), progress=False)
    assert dest.read_bytes() == BODY


def test_an_oversized_partial_file_is_removed(tmp_path):
    part = tmp_path / "a.tar.gz.part"
    part.write_bytes(b"x" * 2000)
    with pytest.raises(dl.DownloadError, match="more than the 1000 expected"):
        dl._transfer("http://127.0.0.1:9/a", part, timeout=1.0, progress=False, max_bytes=1000)
    assert not part.exists()


def test_the_command_stops_an_endless_mirror_in_one_line(mirror, tmp_path, monkeypatch, capsys):
    m = mirror("endless")
    real = dl.dvs_gesture_archives

    def archives(mirror=None):  # the real names, a small cap
        return tuple(dl.Archive(a.filename, a.url, MD5, a.folder, 500_000) for a in real(mirror))

    monkeypatch.setattr(dl, "dvs_gesture_archives", archives)
    monkeypatch.setattr(dl.time, "sleep", lambda s: None)
    code = cli_main(["download", "dvs-gesture", "--root", str(tmp_path), "--mirror", m.url, "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "more than the 500000 bytes expected of ibmGestureTrain.tar.gz" in err and m.url in err
    assert sum(p.stat().st_size for p in tmp_path.rglob("*") if p.is_file()) <= 500_000


def test_the_published_archives_have_caps():
    train, test = dl.dvs_gesture_archives()
    assert train.max_bytes == dl.TRAIN_MAX_BYTES and test.max_bytes == dl.TEST_MAX_BYTES
