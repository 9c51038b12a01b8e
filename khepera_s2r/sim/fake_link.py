"""The fake robot's transports, each serving a ``FakeKhepera`` in real time with the timing and the
faults of a real cable:

- Line time: each byte takes its character time at the baud and the profile's framing (8N2: 11
  bits, 1.15 ms at 9600 baud), in both directions as a UART's, so a command is answered once its
  line end has arrived and a reply reaches the host one character at a time. ``line_time=False``
  (``--line-time off``, ``line-time=off``) answers at memory speed, for tests that do not care.
  The simulated tracker (``T,254``) stands in for an overhead camera, which has its own channel:
  its bytes take no line time.
- ``LineFaults``: byte drop and corruption (robot-to-host, host-to-robot or both), added latency,
  a stall and a disconnect, seeded.
- ``PtyFakeRobot``: the fake on a pseudo-terminal (``khepera-s2r fake-robot`` serves one).
- ``khepera-sim://?arena=paper&seed=0&pose=0.5,0.5,0&lamps=on&drop=0.01``: the same fake in-process
  through ``serial.serial_for_url``; the port's ``.fake`` is its ``FakeKhepera``. Its line runs at
  the ``baud`` key, else at the baud the port was opened with. Importing ``khepera_s2r``
  registers the scheme, so ``SerialRobot("khepera-sim://...")`` just works.

Time: simulated time is the wall-clock time since the fake started, rounded down to a tick. The
owner's loop wakes every tick, so the robot moves (and a position move finishes) with nobody asking.
"""

from __future__ import annotations

import math
import os
import re
import select
import socket
import sys
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

import numpy as np
import serial
from serial.serialutil import PortNotOpenError, SerialBase, SerialException, SerialTimeoutException
from serial.serialutil import Timeout, to_bytes

from ..errors import InputError
from ..seeding import LINK, as_seed, rng
from ..hardware.linetime import char_time_s
from ..hardware.protocol import MAX_LINE
from ..hardware.tracker import TRACKER_TURRET
from ..robot import profile
from .fake_robot import BANNER, FakeKhepera

URL_SCHEME = "khepera-sim"
MAX_PENDING = 4096     # bytes held for a host that stops reading; beyond, a UART FIFO overflows
MAX_WAIT_S = 0.05      # the serving loop looks at its stop flag at least this often
CHUNK_S = 0.004        # bytes on the line are handed over at least this often (and at line ends)

STOPPED, DISCONNECTED, HUNG_UP = "stopped", "disconnected", "hung up"
TRACKER_QUERY = b"T,%d" % TRACKER_TURRET   # the overhead tracker's bytes take no line time


# --- faults ------------------------------------------------------------------------------------

# LineFaults' fields as the fake-robot flags and the URL keys spell them.
FAULT_KEYS = {"drop": "drop", "corrupt": "corrupt", "direction": "fault-direction",
              "latency_s": "latency", "stall_at_s": "stall-at", "stall_for_s": "stall-for",
              "disconnect_at_s": "disconnect-at"}
# Which bytes drop and corrupt hit, as the host sees them: what it reads, what it sends, both.
DIRECTIONS = ("in", "out", "both")


@dataclass(frozen=True)
class LineFaults:
    """What goes wrong on the line. Times are seconds since the fake started. ``drop``:
    probability each byte is lost; ``corrupt``: probability each byte turns into another;
    ``direction``: on which bytes (``in`` robot-to-host, ``out`` host-to-robot, ``both``);
    ``latency_s``: added before each reply; ``stall_at_s``/``stall_for_s``: the line is dead
    for a while (commands and replies lost); ``disconnect_at_s``: the device vanishes."""

    drop: float = 0.0
    corrupt: float = 0.0
    direction: str = "in"
    latency_s: float = 0.0
    stall_at_s: float | None = None
    stall_for_s: float | None = None
    disconnect_at_s: float | None = None

    def __post_init__(self):
        def bad(name, problem):  # named as the user wrote it: a fake-robot flag, a URL key
            return InputError("fake robot", problem, FAULT_KEYS[name])
        for name in ("drop", "corrupt"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise bad(name, f"must be a probability in 0..1, got {v!r}")
        if self.direction not in DIRECTIONS:
            raise bad("direction", f"must be one of {', '.join(DIRECTIONS)}, got {self.direction!r}")
        for name in ("latency_s", "stall_at_s", "stall_for_s", "disconnect_at_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise bad(name, f"must be seconds >= 0, got {v!r}")
        if (self.stall_at_s is None) != (self.stall_for_s is None):
            raise bad("stall_at_s", "a stall needs both its start and its duration")

    @property
    def on_replies(self) -> bool:
        return self.direction != "out"

    @property
    def on_commands(self) -> bool:
        return self.direction != "in"

    def stalled(self, t_s: float) -> bool:
        return self.stall_at_s is not None and self.stall_at_s <= t_s < self.stall_at_s + self.stall_for_s

    def garble(self, data: bytes, gen: np.random.Generator) -> bytes:
        if not (self.drop or self.corrupt) or not data:
            return data
        a = np.frombuffer(data, np.uint8).copy()
        u = gen.random((2, a.size))
        hit = u[1] < self.corrupt
        a[hit] ^= gen.integers(1, 256, int(hit.sum()), dtype=np.uint8)  # non-zero: always another byte
        return a[u[0] >= self.drop].tobytes()


@dataclass(frozen=True)
class FakeSettings:
    """Everything a fake robot is made of. ``lamps`` None keeps the arena's own lamp switches."""

    arena: str = "paper"
    pose: tuple[float, float, float] = (0.5, 0.5, 0.0)
    seed: int = 0
    lamps: bool | None = None
    noise: bool = True
    mode: str = "kinematic"
    banner: bool = True
    faults: LineFaults = field(default_factory=LineFaults)
    baud: int | None = None   # None: the profile's (a khepera-sim:// port: the port's)
    line_time: bool = True

    def __post_init__(self):
        b = self.baud
        if b is not None and (isinstance(b, bool) or not isinstance(b, int) or b < 300):
            raise InputError("fake robot", f"must be an integer >= 300, got {b!r}", "baud")

    @classmethod
    def from_url(cls, url: str) -> FakeSettings:
        """``khepera-sim://?key=value&...``: the keys are the ``fake-robot`` flags (``arena``,
        ``pose``, ``seed``, ``lamps``, ``baud``, ``line-time``, ``drop``, ``corrupt``,
        ``fault-direction``, ``latency``, ``stall-at``, ``stall-for``, ``disconnect-at``) plus
        ``noise``, ``mode`` and ``banner``; on/off for the switches."""
        from .world import parse_pose

        parts = urlsplit(url)
        if parts.scheme != URL_SCHEME or parts.netloc or parts.path not in ("", "/"):
            raise InputError(url, f"expected {URL_SCHEME}://?key=value&...")
        try:
            query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
        except ValueError:
            raise InputError(url, "the query is not key=value pairs joined by &") from None
        opts: dict[str, str] = {}
        for key, values in query.items():
            if len(values) > 1:
                raise InputError(url, "given more than once", key)
            opts[key.replace("_", "-")] = values[0]

        def number(key, kind=float, what="a number"):
            v = opts.pop(key)
            try:
                return kind(v)
            except ValueError:
                raise InputError(url, f"expected {what}, got {v!r}", key) from None

        def switch(key):
            v = opts.pop(key)
            if v not in ("on", "off"):
                raise InputError(url, f"expected on or off, got {v!r}", key)
            return v == "on"

        s, faults = {}, {}
        if "arena" in opts:
            s["arena"] = opts.pop("arena")
        if "pose" in opts:
            s["pose"] = parse_pose(opts.pop("pose"))
        if "seed" in opts:
            s["seed"] = number("seed", int, "an integer")
        if "mode" in opts:
            s["mode"] = opts.pop("mode")
        if "baud" in opts:
            s["baud"] = number("baud", int, "an integer")
        for key in ("lamps", "noise", "banner", "line-time"):
            if key in opts:
                s[key.replace("-", "_")] = switch(key)
        if "fault-direction" in opts:
            faults["direction"] = opts.pop("fault-direction")
        for name, key in FAULT_KEYS.items():
            if key in opts:
                faults[name] = number(key)
        if opts:
            raise InputError(url, "unknown option", sorted(opts)[0])
        return cls(**s, faults=LineFaults(**faults))


def make_fake(settings: FakeSettings) -> FakeKhepera:
    # Imported here: the simulator loads PyBullet, which opening a khepera-sim:// URL needs but
    # importing this module (the URL handler) does not.
    from .arena import load_arena
    from .world import SimRobot, warm_up

    if isinstance(settings.seed, bool) or not isinstance(settings.seed, int) or settings.seed < 0:
        raise InputError("fake robot", f"must be an integer >= 0, got {settings.seed!r}", "seed")
    arena = load_arena(settings.arena)
    if settings.lamps is not None:
        arena = arena.with_lamps(settings.lamps)
    warm_up(arena)   # so that the fake answers its first command in time
    return FakeKhepera(SimRobot(arena, settings.pose, settings.seed, settings.mode, settings.noise))


# --- the robot's end of a byte stream ------------------------------------------------------------

class _Lines:
    """Command lines out of a byte stream: CR, LF and CR LF all end one; empty lines are skipped."""

    def __init__(self):
        self._rest = b""

    def feed(self, data: bytes) -> list[bytes]:
        *lines, self._rest = re.split(rb"[\r\n]", self._rest + data)
        if len(self._rest) > MAX_LINE:  # no line end in sight: answer it (z) and start over
            lines.append(self._rest)
            self._rest = b""
        return [ln for ln in lines if ln]


class _Wire:
    """Serves one file descriptor (a pty master, a socket) in real time until stopped, the fault
    plan disconnects, or the other end goes away. ``char_s`` is one character's line time (0: none);
    the host-to-robot and robot-to-host lines each carry one character at a time."""

    def __init__(self, fake: FakeKhepera, settings: FakeSettings):
        self.fake, self.faults = fake, settings.faults
        self._gen = rng(as_seed(settings.seed), LINK)          # robot-to-host faults
        self._gen_out = rng(as_seed(settings.seed), LINK, 1)   # host-to-robot faults
        self._banner = BANNER if settings.banner else b""
        self.char_s = char_time_s(settings.baud or profile().baud) if settings.line_time else 0.0
        self.stop = threading.Event()

    def boot(self, fd: int) -> None:
        """What the robot says on power-up, before anyone asks (a host opening its port later
        flushes it, as with a robot switched on first)."""
        if self._banner:
            os.write(fd, self.faults.garble(self._banner, self._gen))

    def _arrivals(self, data: bytes, now: float, rx: deque, free_at: float) -> float:
        """Queue the host's bytes at the times their last bit reaches the robot; the line is
        busy until the returned time. Bytes of a tracker query take none."""
        f, c = self.faults, self.char_s
        for part in re.split(rb"(?<=\n)", data):
            if not part:
                continue
            if part.rstrip(b"\r\n") == TRACKER_QUERY or not c:
                due = np.full(len(part), now)
            else:
                free_at = max(free_at, now)
                due = free_at + c * np.arange(1, len(part) + 1)
                free_at = float(due[-1])
            for t, b in zip(due.tolist(), part):
                if f.stalled(t):
                    continue  # the line is dead: this byte never arrives
                got = f.garble(bytes((b,)), self._gen_out) if f.on_commands else (b,)
                rx.extend((t, g) for g in got)   # a lost byte took its time all the same
        return free_at

    def run(self, fd: int) -> str:
        f, fake = self.faults, self.fake
        os.set_blocking(fd, False)
        t0 = time.monotonic()
        lines = _Lines()
        rx: deque[tuple[float, int]] = deque()   # host bytes with the time they arrive
        out: deque[tuple[float, bytes, bool]] = deque()  # replies: when due, paced or not
        tx: deque[tuple[float, int]] = deque()   # reply bytes with the time they reach the host
        rx_free = tx_free = 0.0                  # when each line is next idle
        pending = bytearray()
        while not self.stop.is_set():
            now = time.monotonic() - t0
            if f.disconnect_at_s is not None and now >= f.disconnect_at_s:
                return DISCONNECTED
            while rx and rx[0][0] <= now:
                due, b = rx.popleft()
                for line in lines.feed(bytes((b,))):
                    fake.advance_to(due)  # answered as the robot was when the line end arrived
                    out.append((due + f.latency_s, fake.handle(line),
                                line != TRACKER_QUERY))
            fake.advance_to(now)
            while out and out[0][0] <= now:
                due, reply, paced = out.popleft()
                if f.stalled(due):
                    continue
                if f.on_replies:
                    reply = f.garble(reply, self._gen)
                if paced and self.char_s and reply:
                    ends = max(tx_free, due) + self.char_s * np.arange(1, len(reply) + 1)
                    tx_free = float(ends[-1])
                    tx.extend(zip(ends.tolist(), reply))
                else:  # after whatever is still on the line
                    tx.extend((max(due, tx[-1][0] if tx else due), b) for b in reply)
            while tx and tx[0][0] <= now:
                pending.append(tx.popleft()[1])
            if pending:
                try:
                    del pending[:os.write(fd, pending)]
                except BlockingIOError:
                    pass
                except OSError:
                    return HUNG_UP
                del pending[:-MAX_PENDING]
            wake = min(fake.next_tick_s, out[0][0] if out else math.inf, _chunk_due(rx),
                       _chunk_due(tx), math.inf if f.disconnect_at_s is None else f.disconnect_at_s)
            ready, _, _ = select.select([fd], [fd] if pending else [], [],
                                        min(max(wake - now, 0.0), MAX_WAIT_S))
            if not ready:
                continue
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:
                continue
            except OSError:  # EIO: nobody holds the other end any more
                return HUNG_UP
            if not data:
                return HUNG_UP
            rx_free = self._arrivals(data, time.monotonic() - t0, rx, rx_free)
        return STOPPED


def _chunk_due(q: deque) -> float:
    """When to next move bytes off the line: at a line end, or after ``CHUNK_S`` of bytes (as a
    USB serial adapter hands them over), not at every byte."""
    if not q:
        return math.inf
    first = q[0][0]
    for t, b in q:
        if b == 10 or t >= first + CHUNK_S:
            return t
    return q[-1][0]


class PtyFakeRobot:
    """The fake robot behind a pseudo-terminal: open ``path`` as its serial port. ``serve()`` runs
    in the calling thread (the CLI), ``start()`` in a thread (tests). A disconnect closes the
    master, so the host's port fails as when a USB adapter is pulled."""

    def __init__(self, settings: FakeSettings = FakeSettings()):
        self.settings = settings
        self.fake = make_fake(settings)
        self._wire = _Wire(self.fake, settings)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: bytes pass as sent
        self.path = os.ttyname(self._slave)
        self._wire.boot(self._master)
        self._thread: threading.Thread | None = None
        self.ended: str | None = None  # why serving stopped

    def serve(self) -> str:
        try:
            self.ended = self._wire.run(self._master)
        finally:
            if self.ended != STOPPED:
                self._close_fds()
        return self.ended

    def start(self) -> PtyFakeRobot:
        self._thread = threading.Thread(target=self.serve, name=f"fake-khepera {self.path}", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        """Ask ``serve`` to return (safe from a signal handler)."""
        self._wire.stop.set()

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def close(self) -> None:
        self.request_stop()
        if self._thread is not None:
            self._thread.join(2.0)
        self._close_fds()
        self.fake.close()

    def __enter__(self) -> PtyFakeRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- the khepera-sim:// pyserial URL handler ------------------------------------------------------

class KheperaSimSerial(SerialBase):
    """A pyserial port whose other end is a fake robot served by a thread over a socket pair.
    Settings come from the URL (``FakeSettings.from_url``); without a ``baud`` key the line runs
    at the port's baud rate (framing is the profile's). A disconnect makes every read and write raise ``SerialException``."""

    def __init__(self, *args, **kwargs):
        self.fake: FakeKhepera | None = None
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._wire: _Wire | None = None
        self._rx = bytearray()
        self._eof = False
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        self._settings = settings = FakeSettings.from_url(self.portstr)
        self.fake = make_fake(settings)
        self._wire = _Wire(self.fake, settings)
        self._sock, robot_end = socket.socketpair()
        self._rx, self._eof = bytearray(), False
        self._wire.boot(robot_end.fileno())  # unlike a tty's, this port's open keeps the banner
        self._thread = threading.Thread(target=self._serve, args=(robot_end,), daemon=True,
                                        name="fake-khepera khepera-sim://")
        self._thread.start()
        self.is_open = True
        self._reconfigure_port()

    def _serve(self, robot_end: socket.socket) -> None:
        with robot_end:
            self._wire.run(robot_end.fileno())

    def _reconfigure_port(self) -> None:
        if self._sock is not None:
            self._sock.settimeout(self._write_timeout)
        s = self._settings if self._wire is not None else None
        if s is not None and s.line_time and s.baud is None:
            self._wire.char_s = char_time_s(self._baudrate)  # the robot's jumper matches the host

    def close(self) -> None:
        self.is_open = False
        if self._wire is not None:
            self._wire.stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self.fake is not None:
            self.fake.close()  # kept for a last look at the pose; a reopen builds a new robot
        super().close()

    # --- bytes ---

    def _pull(self, timeout: float | None) -> None:
        """Move what has arrived (waiting up to ``timeout``) into the receive buffer."""
        if self._eof or not select.select([self._sock], [], [], timeout)[0]:
            return
        try:
            chunk = self._sock.recv(65536)
        except (BlockingIOError, socket.timeout):
            return
        except OSError as e:
            raise SerialException(f"read failed: {e}") from None
        if chunk:
            self._rx += chunk
        else:
            self._eof = True

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        timeout = Timeout(self._timeout)
        while len(self._rx) < size and not self._eof:
            self._pull(timeout.time_left())
            if timeout.expired():
                break
        if self._eof and not self._rx:
            raise SerialException("device disconnected")
        data = bytes(self._rx[:size])
        del self._rx[:size]
        return data

    def write(self, data) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        data = to_bytes(data)
        if self._eof:
            raise SerialException("write failed: device disconnected")
        try:
            self._sock.sendall(data)
        except socket.timeout:
            raise SerialTimeoutException("Write timeout") from None
        except OSError as e:
            raise SerialException(f"write failed: {e}") from None
        return len(data)

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        self._pull(0)
        return len(self._rx)

    def reset_input_buffer(self) -> None:
        if not self.is_open:
            raise PortNotOpenError()
        self._rx.clear()
        while not self._eof and select.select([self._sock], [], [], 0)[0]:
            self._pull(0)
            self._rx.clear()

    def reset_output_buffer(self) -> None:
        """Nothing to discard: ``sendall`` has handed every byte to the robot's end."""
        if not self.is_open:
            raise PortNotOpenError()

    # --- modem lines: a three-wire cable ---

    def _update_break_state(self) -> None:
        pass

    def _update_rts_state(self) -> None:
        pass

    def _update_dtr_state(self) -> None:
        pass

    @property
    def cts(self) -> bool:
        return True

    @property
    def dsr(self) -> bool:
        return True

    @property
    def ri(self) -> bool:
        return False

    @property
    def cd(self) -> bool:
        return True


def serial_class_for_url(url: str):
    """pyserial's hook: the class that opens ``url``."""
    return url, KheperaSimSerial
