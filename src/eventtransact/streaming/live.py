"""Live sources through dv-processing (the ``live`` extra): a DV network event stream (``dv://HOST:PORT``, the
protocol of DV and of dv-processing's ``NetworkWriter``) and an attached camera (``camera``, ``camera:NAME``),
and the loop that runs a :class:`~eventtransact.streaming.StreamingRecognizer` on them.

Live means: no pacing (events are taken as they arrive), decisions on the stream's own clock (its
timestamps), ``lag_ms`` of a decision from the arrival of the packet that completed it, drop to newest when
the model falls behind (every event is taken, only the newest decision is made, the others are counted as
skipped), and bounded memory: what arrived since the last decision is taken at once, and more than
``max_backlog_events`` of it is dropped, oldest first (the recogniser then starts a new segment).

dv-processing runs in a child process (``python -m eventtransact.streaming.live``): its reader aborts the process
on some malformed streams and blocks, holding the GIL, while it waits for a stream header; in a child, neither can
take the recogniser down (the run ends with :data:`EXIT_STREAM_FAULT`).

Faults: a server that is not there, or that does not speak the DV protocol, is :class:`NoSource` (one line,
exit 2); a packet that breaks the stream (events outside the sensor, time going back or jumping, more than
``max_packet_events``) ends the run (``on_gap="error"``, :data:`EXIT_STREAM_FAULT`) or is dropped and starts
a new segment (``on_gap="reset"``); a stream that stops (no events for ``idle_timeout_s``) or a server that goes
away ends the run with :data:`EXIT_STREAM_ENDED`, or is reconnected every ``reconnect_s`` seconds.
"""

from __future__ import annotations

import math
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from typing import TextIO

import numpy as np

from eventtransact.events.types import EVENT_DTYPE, EventFormatError
from eventtransact.streaming.types import Decision, EventPacket

__all__ = ["EXIT_STREAM_ENDED", "EXIT_STREAM_FAULT", "LIVE_SCHEMES", "CameraSource", "DVNetworkSource", "LiveRun",
           "LiveStats", "NoSource", "is_live", "open_live", "pump", "run_live"]

#: Exit statuses of a live run (beside the commands' 0, 1, 2, 130 and 143): the stream ended (the server closed the
#: connection, the camera went away, or no events came for ``idle_timeout_s``), or a packet broke it (``--on-gap error``,
#: or the connection sent data that is not a DV stream).
EXIT_STREAM_ENDED = 3
EXIT_STREAM_FAULT = 4
LIVE_SCHEMES = ("dv://", "camera")
#: Timestamps a live packet may carry: 0 to 2**53 microseconds (285 years; exact in float64 on the frame grid).
MAX_TIME_US = 1 << 53
#: The DV network protocol opens with a size-prefixed flatbuffer header whose identifier is ``IOHE``.
_DV_HEADER_ID = b"IOHE"


class NoSource(OSError):
    """The live source is not there (no server, not a DV stream, no camera): one line for the user."""


def is_live(spec: str) -> bool:
    """Whether ``--input`` names a live source (``dv://HOST:PORT``, ``camera``, ``camera:NAME``)."""
    s = str(spec)
    return s.startswith("dv://") or s == "camera" or s.startswith("camera:")


def _dv() -> None:
    """Check that dv-processing is installed (it is imported by the reader process only)."""
    import importlib.util

    if importlib.util.find_spec("dv_processing") is None:
        raise NoSource("live sources need dv-processing: pip install 'eventtransact[live]' "
                       "(or pip install dv-processing)")


def store_to_events(store) -> np.ndarray:
    """A dv-processing ``EventStore`` as the project's event array (``timestamp, x, y, polarity`` ->
    ``x, y, t, p``)."""
    raw = store.numpy()
    ev = np.empty(raw.shape[0], dtype=EVENT_DTYPE)
    ev["x"], ev["y"], ev["t"], ev["p"] = raw["x"], raw["y"], raw["timestamp"], raw["polarity"]
    return ev


@dataclass
class _Batch:
    events: np.ndarray
    arrival: float  # time.time() when the reader took it from dv-processing


@dataclass
class _Hole:
    """Events dropped before they were taken (the reader's queue was full): the stream has a hole there."""

    events: int


# -- the reader process ----------------------------------------------------------------------------
# dv-processing runs in a child process: its reader aborts the process (std::terminate) on some malformed streams,
# and blocks, holding the GIL, while it waits for a header. The child sends length-prefixed pickled messages on its
# stdout: ("opened", resolution, camera name), ("error", message), ("events", array, arrival),
# ("too_big", size, arrival), ("broken", message), ("ended",).


def _send(out, message) -> None:
    import pickle

    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    out.write(struct.pack("<Q", len(data)))
    out.write(data)
    out.flush()


def _open_reader(dv, kind: str, target: str):
    """The dv-processing input of ``kind`` (``network``: ``HOST:PORT``; ``camera``: a name or ``""``)."""
    if kind == "network":
        host, _, port = target.rpartition(":")
        return dv.io.NetworkReader(host, int(port))
    found = list(dv.io.camera.discover())
    if not found:
        raise NoSource("no camera attached: dv-processing found no event camera (DVS128, DAVIS, DVXplorer) on USB; "
                       "attach one (and check its USB permissions), or read a network stream with --input "
                       "dv://HOST:PORT")
    names = [f"{d.cameraModel}_{d.serialNumber}" for d in found]
    match = [d for d, n in zip(found, names, strict=True) if not target or target in (d.serialNumber, n)]
    if not match:
        raise NoSource(f"no camera {target!r} attached (attached: {', '.join(names)})")
    return dv.io.camera.open(match[0].serialNumber)


def pump(reader, send: Callable, max_packet_events: int, should_stop: Callable[[], bool] = lambda: False,
         idle_sleep_s: float = 0.0005) -> None:
    """Send every batch of dv-processing input ``reader`` until it ends: a batch over ``max_packet_events`` is
    reported by its size, never converted; a failing read is ``("broken", message)``."""
    while not should_stop():
        try:
            store = reader.getNextEventBatch()
        except RuntimeError as err:
            send(("broken", str(err).splitlines()[0] if str(err) else type(err).__name__))
            return
        if store is None:
            if not reader.isRunning():
                send(("ended",))
                return
            time.sleep(idle_sleep_s)
            continue
        size = int(store.size())
        if size > max_packet_events:
            send(("too_big", size, time.time()))
        elif size:
            send(("events", store_to_events(store), time.time()))


def _reader_main(argv: list[str]) -> None:  # pragma: no cover - runs in the child process
    """``network HOST:PORT MAX`` or ``camera NAME MAX``: open the input and pump it to stdout until stdin closes."""
    import os
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent ends the run (and this process) on Ctrl-C
    out = os.fdopen(os.dup(1), "wb")
    sys.stdout = sys.stderr  # nothing else may write to the message pipe
    kind, target, max_events = argv[0], argv[1], int(argv[2])
    closed, started = threading.Event(), threading.Event()

    def watch_stdin() -> None:  # b"s": start; the parent closes stdin (or dies): stop
        while True:
            byte = sys.stdin.buffer.read(1)
            if not byte:
                break
            if byte == b"s":
                started.set()
        closed.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    try:
        import dv_processing as dv

        try:
            reader = _open_reader(dv, kind, target)
        except NoSource as err:
            _send(out, ("error", str(err)))
            return
        except (RuntimeError, IndexError, ValueError) as err:
            _send(out, ("error", str(err).splitlines()[0] if str(err) else type(err).__name__))
            return
        if not reader.isEventStreamAvailable():
            _send(out, ("error", "the source serves no event stream"))
            return
        res = reader.getEventResolution()
        try:
            name = str(reader.getCameraName())
        except Exception:  # noqa: BLE001 - a name is a courtesy
            name = ""
        _send(out, ("opened", None if res is None else (int(res[0]), int(res[1])), name))
        discarded = 0  # until the recogniser is ready, what arrives is read and dropped (it would be a backlog)
        while not started.is_set() and not closed.is_set():
            try:
                store = reader.getNextEventBatch()
            except RuntimeError as err:
                _send(out, ("broken", str(err).splitlines()[0] if str(err) else type(err).__name__))
                return
            if store is None:
                time.sleep(0.0005)
            else:
                discarded += int(store.size())
        _send(out, ("started", discarded))
        pump(reader, lambda m: _send(out, m), max_events, closed.is_set)
    except BrokenPipeError:
        pass
    finally:
        try:
            out.close()
        except OSError:
            pass
        os._exit(0)  # no destructor of dv-processing may block the exit


class _DVSource:
    """What the network and camera sources share: dv-processing's input, read by a child process (see above), its
    messages collected by a thread into a queue of at most ``max_queue_events`` events (beyond it the oldest are
    dropped: a hole in the stream)."""

    name = "live source"
    kind = ""

    def __init__(self, *, max_packet_events: int = 10_000_000, max_queue_events: int = 4_000_000,
                 start_timeout_s: float = 60.0) -> None:
        self.max_packet_events = int(max_packet_events)
        self.max_queue_events = int(max_queue_events)
        self.start_timeout_s = float(start_timeout_s)
        self.sensor_size: tuple[int, int] | None = None
        self.camera_name = ""
        self.proc = None
        self._queue: deque = deque()
        self._queued = 0
        self._lock = threading.Lock()
        self._stderr: deque[str] = deque(maxlen=20)
        self._opened_msg = None
        self._got = threading.Event()
        self._started = threading.Event()
        self.started = False
        self.discarded_at_start = 0

    def _target(self) -> str:  # pragma: no cover - per source
        raise NotImplementedError

    def _prepare(self) -> None:
        """Checks made in this process before the reader starts (the network source's probe)."""

    def open(self) -> None:
        self.close()
        self._prepare()
        self._queue, self._queued, self._opened_msg = deque(), 0, None
        self._got, self._started, self.started, self.discarded_at_start = threading.Event(), threading.Event(), False, 0
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "eventtransact.streaming.live", self.kind, self._target(), str(self.max_packet_events)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        threading.Thread(target=self._read_messages, args=(self.proc,), daemon=True).start()
        threading.Thread(target=self._read_stderr, args=(self.proc,), daemon=True).start()
        if not self._got.wait(self.start_timeout_s):
            self.close()
            raise NoSource(f"{self.name}: the reader did not start within {self.start_timeout_s:g} s")
        msg = self._opened_msg
        if msg is None or msg[0] != "opened":
            self.close()
            if msg is not None and msg[0] == "error":
                if "Connection refused" in msg[1]:
                    raise NoSource(f"no DV event stream server at {self.name} (connection refused); start the server "
                                   "(DV's network output, or dv-processing's NetworkWriter) or check HOST:PORT")
                raise NoSource(msg[1] if msg[1].startswith(("no ", "the ")) else f"{self.name}: {msg[1]}")
            raise NoSource(f"{self.name}: the reader ended before the stream opened{self._why_died()}")
        self.sensor_size, self.camera_name = msg[1], msg[2]

    def start(self, timeout_s: float = 10.0) -> None:
        """Start taking events (until now the reader drops what arrives: the recogniser was not ready); returns
        once the reader has started, so the first event used is one that arrives after this call."""
        if self.proc is None or self.started:
            return
        try:
            self.proc.stdin.write(b"s")
            self.proc.stdin.flush()
        except OSError:
            pass  # the reader has gone: poll says so
        self._started.wait(timeout_s)
        self.started = True

    def _why_died(self) -> str:
        if self.proc is None:
            return ""
        try:
            code = self.proc.wait(2)
        except subprocess.TimeoutExpired:
            return ""
        tail = " | ".join(line for line in self._stderr if line.strip())[-300:]
        return f" (the reader process exited with status {code}{': ' + tail if tail else ''})"

    def _read_messages(self, proc) -> None:
        import pickle

        pipe = proc.stdout
        try:
            while True:
                head = pipe.read(8)
                if len(head) < 8:
                    break
                data = pipe.read(struct.unpack("<Q", head)[0])
                msg = pickle.loads(data)
                if self._opened_msg is None:
                    self._opened_msg = msg
                    self._got.set()
                    continue
                if msg[0] == "started":
                    self.discarded_at_start = int(msg[1])
                    self._started.set()
                    continue
                with self._lock:
                    if msg[0] == "events":
                        self._queue.append(_Batch(msg[1], msg[2]))
                        self._queued += msg[1].shape[0]
                        dropped = 0
                        while self._queued > self.max_queue_events and len(self._queue) > 1:
                            old = self._queue.popleft()
                            if isinstance(old, _Batch):
                                self._queued -= old.events.shape[0]
                                dropped += old.events.shape[0]
                            elif isinstance(old, _Hole):
                                dropped += old.events
                        if dropped:
                            self._queue.appendleft(_Hole(dropped))
                    elif msg[0] == "too_big":
                        self._queue.append(EventFormatError(
                            f"a packet of {msg[1]:,} events arrived, more than --max-packet-events "
                            f"{self.max_packet_events:,}"))
                    else:
                        self._queue.append(msg)
        except (OSError, EOFError, pickle.UnpicklingError, struct.error):
            pass
        finally:
            self._got.set()

    def _read_stderr(self, proc) -> None:
        for line in iter(proc.stderr.readline, b""):
            self._stderr.append(line.decode(errors="replace").rstrip())

    def close(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(2)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)

    def poll(self, max_events: int, max_s: float = 0.05) -> list | None:
        """The batches that arrived since the last call (the stream's packets, in order), up to about ``max_events``
        events; ``None`` once the source has ended. A packet over ``max_packet_events`` comes as an
        :class:`EventFormatError`, dropped events as a ``_Hole``; a broken connection raises ``RuntimeError``."""
        if self.proc is None:
            return None
        out: list = []
        n = 0
        with self._lock:
            while self._queue and n < max_events:
                item = self._queue.popleft()
                if isinstance(item, tuple):
                    if item[0] == "broken":
                        raise RuntimeError(item[1])
                    if item[0] == "ended":
                        self._queue.appendleft(item)
                        if out:
                            return out
                        return None
                    continue
                if isinstance(item, _Batch):
                    self._queued -= item.events.shape[0]
                    n += item.events.shape[0]
                out.append(item)
        if not out and self.proc.poll() is not None and not self._queue:
            code = self.proc.returncode
            if code != 0:
                raise RuntimeError(f"the reader process died on the stream (exit status {code}; dv-processing "
                                   "aborts on data that is not a DV event stream)")
            return None
        return out


class DVNetworkSource(_DVSource):
    """The DV network event stream at ``host:port`` (``dv://HOST:PORT``), as DV or dv-processing's
    ``NetworkWriter`` serve it. :meth:`open` checks first, with a plain socket and ``connect_timeout_s``, that a
    server answers with a DV stream header (dv-processing's reader would wait for one indefinitely)."""

    kind = "network"

    def __init__(self, host: str, port: int, *, connect_timeout_s: float = 5.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.host, self.port, self.connect_timeout_s = host, int(port), float(connect_timeout_s)
        self.name = f"dv://{host}:{port}"

    def _target(self) -> str:
        return f"{self.host}:{self.port}"

    def _prepare(self) -> None:
        _dv()
        self._probe()

    def _probe(self) -> None:
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        except OSError as err:
            raise NoSource(f"no DV event stream server at {self.name} ({err.strerror or err}); start the server "
                           "(DV's network output, or dv-processing's NetworkWriter) or check HOST:PORT") from None
        head = b""
        try:
            with sock:
                deadline = time.monotonic() + self.connect_timeout_s
                while len(head) < 12:
                    sock.settimeout(max(0.01, deadline - time.monotonic()))
                    chunk = sock.recv(12 - len(head))
                    if not chunk:
                        raise NoSource(f"{self.name} closed the connection before sending a DV stream header")
                    head += chunk
        except TimeoutError:
            raise NoSource(f"{self.name} sent no DV stream header within {self.connect_timeout_s:g} s "
                           "(not a DV event stream server?)") from None
        except OSError as err:
            if isinstance(err, NoSource):
                raise
            raise NoSource(f"{self.name}: the connection failed before a DV stream header ({err})") from None
        size = struct.unpack("<i", head[:4])[0]
        if head[8:12] != _DV_HEADER_ID or not 0 < size < (16 << 20):
            raise NoSource(f"{self.name} does not speak the DV network protocol (its first bytes are not a DV stream "
                           "header)")


class CameraSource(_DVSource):
    """An attached camera (``camera``: the first one found; ``camera:NAME``: the one whose serial number or
    ``MODEL_SERIAL`` name is NAME), through ``dv_processing.io.camera.open``."""

    kind = "camera"

    def __init__(self, name: str | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.wanted = name or ""
        self.name = f"camera:{name}" if name else "camera"

    def _target(self) -> str:
        return self.wanted

    def _prepare(self) -> None:
        _dv()  # the extra is installed: else one line here rather than in the reader


def open_live(spec: str, **kwargs) -> _DVSource:
    """The live source ``spec`` names (not yet opened): ``dv://HOST:PORT``, ``camera`` or ``camera:NAME``."""
    s = str(spec)
    if s.startswith("dv://"):
        hostport = s[len("dv://"):].rstrip("/")
        host, sep, port = hostport.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise NoSource(f"--input {s}: expected dv://HOST:PORT (e.g. dv://127.0.0.1:7777)")
        return DVNetworkSource(host.strip("[]"), int(port), **{k: v for k, v in kwargs.items()
                                                                 if k in ("connect_timeout_s", "max_packet_events")})
    if s == "camera" or s.startswith("camera:"):
        return CameraSource(s.partition(":")[2] or None,
                            **{k: v for k, v in kwargs.items() if k == "max_packet_events"})
    raise NoSource(f"--input {s}: not a live source (dv://HOST:PORT, camera or camera:NAME)")


@dataclass
class LiveStats:
    """What a live run did beside the recogniser's summary."""

    source: str = ""
    camera: str = ""
    packets: int = 0
    dropped_events: int = 0  # dropped to keep memory bounded (backlog over max_backlog_events)
    bad_packets: int = 0  # packets that broke the stream (dropped with on_gap="reset")
    reconnects: int = 0
    discarded_at_start: int = 0  # events that arrived while the recogniser loaded (before it was ready): not used
    max_backlog_events: int = 0  # the most events taken at once
    buffer_capacity: int = 0  # the recogniser's event buffer at its largest
    ended: str = ""  # why the run ended
    exit_code: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class LiveRun:
    """A live run's settings (see the module docstring)."""

    on_gap: str = "error"
    reconnect_s: float | None = None
    idle_timeout_s: float = 10.0
    max_backlog_events: int = 2_000_000
    poll_s: float = 0.002
    log: TextIO | None = None
    stats: LiveStats = field(default_factory=LiveStats)
    _notes: int = 0

    def note(self, text: str) -> None:
        if self.log is not None:
            self.log.write(text + "\n")
            self.log.flush()


def _time_problem(ev: np.ndarray) -> str | None:
    t = ev["t"]
    if t.shape[0] and (int(t.min()) < 0 or int(t.max()) >= MAX_TIME_US):
        bad = int(t[(t < 0) | (t >= MAX_TIME_US)][0])
        return f"a packet holds timestamp {bad} us, outside 0 .. 2**53 us (a broken clock)"
    return None


def run_live(
    rec,
    source: _DVSource,
    emit: Callable[[list[Decision], list[float | None]], None],
    settings: LiveRun,
    should_stop: Callable[[], bool] = lambda: False,
) -> LiveStats:
    """Run recogniser ``rec`` on the opened ``source`` until it ends, a packet breaks it (``on_gap="error"``) or
    ``should_stop()``; ``emit(decisions, lags_ms)`` gets each round's decisions. Returns the stats with
    ``ended`` and ``exit_code`` set (0 when stopped)."""
    st = settings.stats
    st.source, st.camera = source.name, source.camera_name
    source.start()
    st.discarded_at_start += source.discarded_at_start
    last_data = time.monotonic()

    def end(code: int, why: str) -> LiveStats:
        st.exit_code, st.ended = code, why
        return st

    while True:
        if should_stop():
            emit(*_with_lags(rec.finish(), [], time.time()))
            return end(0, "stopped")
        try:
            batches = source.poll(settings.max_backlog_events)
        except RuntimeError as err:  # the connection broke or sent garbage
            why = f"the connection to {source.name} failed: {str(err).splitlines()[0]}"
            if settings.reconnect_s is None:
                emit(*_with_lags(rec.finish(), [], time.time()))
                return end(EXIT_STREAM_FAULT, why)
            batches = None
            settings.note(f"note: {why}")
        if batches is None:  # ended: the server went away, the camera was unplugged
            emit(*_with_lags(rec.finish(), [], time.time()))
            why = f"{source.name} ended the stream (the server closed the connection or the camera went away)"
            if settings.reconnect_s is None:
                return end(EXIT_STREAM_ENDED, why)
            if not _reconnect(source, settings, why, should_stop):
                return end(0, "stopped")
            rec.reset()  # the stream's clock may have restarted
            last_data = time.monotonic()
            continue
        if not batches:
            if time.monotonic() - last_data > settings.idle_timeout_s:
                emit(*_with_lags(rec.finish(), [], time.time()))
                why = f"no events from {source.name} for {settings.idle_timeout_s:g} s (the stream stopped)"
                if settings.reconnect_s is None:
                    return end(EXIT_STREAM_ENDED, why)
                source.close()
                if not _reconnect(source, settings, why, should_stop):
                    return end(0, "stopped")
                rec.reset()
                last_data = time.monotonic()
            time.sleep(settings.poll_s)
            continue
        last_data = time.monotonic()
        code = _take(rec, batches, emit, settings)
        st.buffer_capacity = max(st.buffer_capacity, int(rec.buffer_capacity))
        if code is not None:
            emit(*_with_lags(rec.finish(), [], time.time()))
            return end(EXIT_STREAM_FAULT, code)


def _reconnect(source: _DVSource, settings: LiveRun, why: str, should_stop: Callable[[], bool]) -> bool:
    """Retry ``source.open()`` every ``reconnect_s`` until it opens (True) or ``should_stop()`` (False)."""
    settings.note(f"note: {why}; reconnecting every {settings.reconnect_s:g} s (--reconnect)")
    source.close()
    while True:
        deadline = time.monotonic() + float(settings.reconnect_s)
        while time.monotonic() < deadline:
            if should_stop():
                return False
            time.sleep(min(0.05, float(settings.reconnect_s)))
        try:
            source.open()
        except NoSource as err:
            settings.note(f"note: still no stream: {err}")
            continue
        source.start()
        settings.stats.reconnects += 1
        settings.stats.discarded_at_start += source.discarded_at_start
        settings.note(f"note: reconnected to {source.name}; a new segment starts")
        return True


def _take(rec, batches: list, emit, settings: LiveRun) -> str | None:
    """Feed one round of batches (drop to newest); returns why the stream broke (``on_gap="error"``), else None."""
    st = settings.stats
    total = sum(b.events.shape[0] for b in batches if isinstance(b, _Batch))
    st.max_backlog_events = max(st.max_backlog_events, total)
    if total > settings.max_backlog_events:  # keep the newest; the hole starts a new segment
        keep, n = [], 0
        for b in reversed(batches):
            size = b.events.shape[0] if isinstance(b, _Batch) else 0
            if n + size > settings.max_backlog_events and keep:
                st.dropped_events += size
                continue
            keep.append(b)
            n += size
        batches = keep[::-1]
        rec.reset()
    fed: list[_Batch] = []
    decisions: list[Decision] = []
    last = max((i for i, b in enumerate(batches) if isinstance(b, _Batch)), default=-1)
    for i, b in enumerate(batches):
        if isinstance(b, _Hole):  # the reader's queue overflowed: a new segment after the hole
            st.dropped_events += b.events
            rec.reset()
            continue
        st.packets += 1
        try:
            if isinstance(b, Exception):
                raise b
            problem = _time_problem(b.events)
            if problem is not None:
                raise EventFormatError(problem)
            decisions += rec.feed(EventPacket(b.events, None), decide="latest" if i == last else "none")
            fed.append(b)
        except EventFormatError as err:
            if settings.on_gap == "error":
                emit(*_with_lags(decisions, fed, time.time()))
                return f"packet {st.packets} broke the stream: {err}"
            st.bad_packets += 1
            if st.bad_packets <= 5 or math.log2(st.bad_packets).is_integer():
                settings.note(f"note: packet {st.packets} dropped, a new segment starts (--on-gap reset; "
                              f"{st.bad_packets} so far): {err}")
            rec.reset()
    emit(*_with_lags(decisions, fed, time.time()))
    return None


def _with_lags(decisions: list[Decision], batches: Iterable[_Batch], now: float) -> tuple[list[Decision], list]:
    """Each decision with its lag: from the arrival of the first packet holding an event at or after its time (the
    one that completed it) to when it was made; a decision completed by the end of the stream: None."""
    batches = list(batches)
    lasts = [int(b.events["t"][-1]) for b in batches]
    lags: list[float | None] = []
    for d in decisions:
        arrival = next((b.arrival for b, t in zip(batches, lasts, strict=True) if t >= d.t_us), None)
        lags.append(None if arrival is None else max(0.0, (d.wall_time or now) - arrival) * 1e3)
    return decisions, lags


if __name__ == "__main__":  # pragma: no cover - the reader process
    _reader_main(sys.argv[1:])
