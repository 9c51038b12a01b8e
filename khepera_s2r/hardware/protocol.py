"""The Khepera's serial ASCII protocol: encoding commands and decoding replies, nothing else (no I/O).

A command is one upper-case letter and optional comma-separated decimal integers, ended by LF
(``D,5,-5\\n``); the robot accepts CR or LF. The reply is the same letter in lower case, then
``,values`` if any, ended by CR LF (``n,12,0,3,1023,80,7,0,0\\r\\n``); a malformed command gets
``z,<text>``. Sources: the K-Team Khepera user manual (its serial protocol chapter) and the
Khepera drivers of the Player project and of Michel's Khepera Simulator.

Host side: ``encode`` (a bad argument is a programming error: ``ValueError``) and ``decode`` (a bad
reply is the link's fault: ``ProtocolError`` carrying a ``kind`` the driver counts, ``ErrorReply``
for ``z``). Robot side, for the fake robot: ``parse_command`` and ``format_reply``.
"""

from __future__ import annotations

import operator
import re
from dataclasses import dataclass
from functools import lru_cache

from ..errors import KheperaError
from ..robot import profile

Value = int | str
Bounds = tuple[int, int]

# Wire-format facts of the firmware (not robot calibration, so not in the profile).
ADC_MAX = 2**10 - 1                 # N, O and I read 10-bit A/D converters
PWM_MAX = 255                       # P,pl,pr: -255..255
INT32: Bounds = (-2**31, 2**31 - 1)  # position counters and other firmware longs
GAIN: Bounds = (0, 2**31 - 1)       # PID gains (A, F): non-negative firmware integers
ACCEL: Bounds = (0, 2**15 - 1)      # J accelerations, (pulse/256)/10 ms^2; default 64 (range unsure)
ADC_CHANNELS: Bounds = (0, 5)       # I,ch: the Khepera's six A/D inputs (unsure)
TURRET_ID: Bounds = (0, 255)
MAX_LINE = 1024                     # longest line either side accepts (turret replies are the long ones)

LINE_END = b"\r\n"                  # what the robot sends
COMMAND_END = b"\n"                 # what the host sends

_INT = re.compile(r"[+-]?[0-9]+\Z")
_VERSION = re.compile(r"[0-9]+(\.[0-9]+)*\Z")
_TURRET_TOKEN = re.compile(r"[!-+\--~]+\Z")  # printable ASCII without space or comma: a turret token


class ProtocolError(KheperaError):
    """A line that does not follow the protocol. ``kind`` is one of ``silence`` (nothing came),
    ``torn`` (no line end), ``garbled`` (not the protocol's syntax), ``wrong_letter``, ``fields``
    (wrong count), ``range`` (a value out of range), ``unknown`` (no such command), ``error_reply``."""

    def __init__(self, kind: str, expected: str, got: bytes, problem: str):
        self.kind, self.expected, self.got, self.problem = kind, expected, bytes(got), problem
        shown = self.got if len(self.got) <= 60 else self.got[:57] + b"..."
        super().__init__(f"{problem} (expected {expected}, got {shown!r})")


class ErrorReply(ProtocolError):
    """The robot answered ``z``: it could not parse or does not know the command it received.
    ``text`` is what followed ``z,``."""

    def __init__(self, expected: str, got: bytes, text: str):
        self.text = text
        super().__init__("error_reply", expected, got, f"robot replied z: {text or '(no text)'}")


@dataclass(frozen=True)
class Command:
    """One row of the command table: the ranges of its arguments and of its integer reply fields.
    ``B`` (version strings) and ``T`` (turret pass-through) have free-form parts handled by name."""

    letter: str
    meaning: str
    args: tuple[Bounds, ...] = ()
    reply: tuple[Bounds, ...] = ()


@lru_cache(maxsize=None)
def commands() -> dict[str, Command]:
    """The command table, keyed by upper-case letter. Built on first use from the robot profile
    (speed cap, number of sensors)."""
    p = profile()
    speed = (-p.speed_max_units, p.speed_max_units)
    adc = (0, ADC_MAX)
    sensors = (adc,) * len(p.sensor_names)
    rows = [
        Command("A", "set speed PID gains Kp, Ki, Kd", (GAIN,) * 3),
        Command("B", "read BIOS and protocol versions"),
        Command("C", "move to position (pulses)", (INT32,) * 2),
        Command("D", "set wheel speeds (pulses/10 ms)", (speed,) * 2),
        Command("E", "read wheel speeds", reply=(INT32,) * 2),
        Command("F", "set position PID gains Kp, Ki, Kd", (GAIN,) * 3),
        Command("G", "set position counters (pulses)", (INT32,) * 2),
        Command("H", "read position counters (pulses)", reply=(INT32,) * 2),
        Command("I", "read an A/D channel", (ADC_CHANNELS,), reply=(adc,)),
        Command("J", "set position-mode speed profile", ((0, p.speed_max_units), ACCEL) * 2),
        Command("K", "read motion controller status", reply=(INT32,) * 6),
        Command("L", "set LED n (0, 1) off, on or toggle (0, 1, 2)", ((0, 1), (0, 2))),
        Command("N", "read proximity sensors", reply=sensors),
        Command("O", "read ambient light sensors", reply=sensors),
        Command("P", "set motor PWM", ((-PWM_MAX, PWM_MAX),) * 2),
        Command("T", "turret pass-through: T,id,..."),
    ]
    return {c.letter: c for c in rows}


def _command(letter: str) -> Command | None:
    return commands().get(letter.upper()) if isinstance(letter, str) and len(letter) == 1 else None


def _arg_problem(cmd: Command, args: tuple[Value, ...]) -> tuple[str, str] | None:
    """(kind, problem) if ``args`` do not fit ``cmd``, else None. Shared by both sides."""
    if cmd.letter == "T":
        if not args or not isinstance(args[0], int):
            return "fields", "T needs a turret id first"
        lo, hi = TURRET_ID
        if not lo <= args[0] <= hi:
            return "range", f"T turret id {args[0]} is outside {lo}..{hi}"
        for a in args[1:]:
            if isinstance(a, str) and not _TURRET_TOKEN.match(a):
                return "garbled", f"T token {a!r} is not printable ASCII without spaces or commas"
        return None
    if len(args) != len(cmd.args):
        return "fields", f"{cmd.letter} takes {len(cmd.args)} argument(s), got {len(args)}"
    for i, (a, (lo, hi)) in enumerate(zip(args, cmd.args)):
        if not isinstance(a, int):
            return "garbled", f"{cmd.letter} argument {i + 1} must be an integer, got {a!r}"
        if not lo <= a <= hi:
            return "range", f"{cmd.letter} argument {i + 1} = {a} is outside {lo}..{hi}"
    return None


def _as_value(v: object, allow_str: bool) -> Value:
    if isinstance(v, str) and allow_str:
        return v
    if isinstance(v, bool):
        raise ValueError(f"expected an integer, got {v!r}")
    try:
        return operator.index(v)  # int and numpy integers; floats are refused, not rounded
    except TypeError:
        raise ValueError(f"expected an integer, got {v!r}") from None


def encode(letter: str, *args: int | str) -> bytes:
    """The bytes of one command, e.g. ``encode("D", 5, -5) == b"D,5,-5\\n"``. Only ``T`` takes
    string tokens (after its integer turret id)."""
    cmd = _command(letter)
    if cmd is None or letter != cmd.letter:
        raise ValueError(f"unknown command {letter!r}; expected one of {''.join(commands())}")
    values = tuple(_as_value(a, allow_str=cmd.letter == "T" and i > 0) for i, a in enumerate(args))
    bad = _arg_problem(cmd, values)
    if bad:
        raise ValueError(bad[1])
    return ",".join((cmd.letter, *map(str, values))).encode("ascii") + COMMAND_END


def _split_line(line: bytes, expected: str) -> list[str]:
    """The comma-separated fields of one CR LF or LF terminated line, letter first."""
    if not line:
        raise ProtocolError("silence", expected, line, "no reply")
    if not line.endswith(b"\n"):
        raise ProtocolError("torn", expected, line, "reply cut off before its line end")
    body = line[:-2] if line.endswith(b"\r\n") else line[:-1]
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("garbled", expected, line, "non-ASCII bytes in reply") from None
    if not text.isprintable():
        raise ProtocolError("garbled", expected, line, "control characters in reply")
    return text.split(",")


def _int(field: str, expected: str, line: bytes) -> int:
    if not _INT.match(field):
        raise ProtocolError("garbled", expected, line, f"field {field!r} is not an integer")
    return int(field)


def decode(letter: str, line: bytes) -> tuple[Value, ...]:
    """The values of the reply ``line`` to command ``letter`` (either case), checked: the
    lower-case letter, the field count and each field's range. ``B`` gives two version strings
    (``"5.02"`` is not the float 5.02 to a firmware), ``T`` the turret id and its raw fields,
    set-commands nothing. Raises ``ErrorReply`` for ``z``, else ``ProtocolError``."""
    cmd = _command(letter)
    if cmd is None:
        raise ValueError(f"unknown command {letter!r}")
    want = cmd.letter.lower()
    expected = f"reply {want!r}"
    fields = _split_line(line, expected)
    head, rest = fields[0], fields[1:]
    if head == "z":
        raise ErrorReply(expected, line, ",".join(rest))
    if head != want:
        kind = "wrong_letter" if head.upper() in commands() and head.islower() else "garbled"
        raise ProtocolError(kind, expected, line, f"reply starts {head[:8]!r}")
    if cmd.letter == "B":
        if len(rest) != 2 or not all(_VERSION.match(f) for f in rest):
            raise ProtocolError("fields", expected, line, "expected two version numbers")
        return tuple(rest)
    if cmd.letter == "T":
        if not rest:
            raise ProtocolError("fields", expected, line, "turret reply without its id")
        return (_int(rest[0], expected, line), *rest[1:])
    if len(rest) != len(cmd.reply):
        raise ProtocolError("fields", expected, line,
                            f"expected {len(cmd.reply)} field(s), got {len(rest)}")
    values = tuple(_int(f, expected, line) for f in rest)
    for i, (v, (lo, hi)) in enumerate(zip(values, cmd.reply)):
        if not lo <= v <= hi:
            raise ProtocolError("range", expected, line, f"field {i + 1} = {v} is outside {lo}..{hi}")
    return values


def parse_command(line: bytes) -> tuple[str, tuple[Value, ...]]:
    """Robot side: (letter, args) of one received command line (CR, LF or CR LF ended, or bare).
    Raises ``ProtocolError`` for anything the firmware would answer with ``z``."""
    expected = "a command"
    body = line[:-1] if line.endswith((b"\n", b"\r")) else line
    body = body[:-1] if body.endswith(b"\r") else body
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("garbled", expected, line, "non-ASCII bytes in command") from None
    if not text or not text.isprintable() or len(line) > MAX_LINE:
        raise ProtocolError("garbled", expected, line, "empty, overlong or control characters")
    letter, *fields = text.split(",")
    cmd = _command(letter)
    if cmd is None or letter != cmd.letter:
        raise ProtocolError("unknown", expected, line, f"unknown command {letter[:8]!r}")
    if cmd.letter == "T":
        args = tuple(int(f) if _INT.match(f) else f for f in fields)
    else:
        args = tuple(_int(f, expected, line) for f in fields)
    bad = _arg_problem(cmd, args)
    if bad:
        raise ProtocolError(bad[0], expected, line, bad[1])
    return cmd.letter, args


def format_reply(letter: str, *values: int | str) -> bytes:
    """Robot side: the reply line, e.g. ``format_reply("N", 12, 0, ...) == b"n,12,0,...\\r\\n"``.
    ``letter`` is the command's (either case) or ``z`` for the error reply. The result is checked
    with ``decode``, so the fake robot cannot send what the driver would reject (a bug: ValueError)."""
    if letter in ("z", "Z"):
        out = ",".join(("z", *map(str, values)))
        if not out.isprintable() or not out.isascii():
            raise ValueError(f"error reply text must be printable ASCII, got {out!r}")
        return out.encode("ascii") + LINE_END
    cmd = _command(letter)
    if cmd is None:
        raise ValueError(f"unknown command {letter!r}")
    vals = [_as_value(v, allow_str=cmd.letter in "BT") for v in values]
    text = ",".join((cmd.letter.lower(), *map(str, vals)))
    if not text.isascii():
        raise ValueError(f"reply must be ASCII, got {text!r}")
    out = text.encode("ascii") + LINE_END
    try:
        decoded = decode(cmd.letter, out)
    except ProtocolError as e:
        raise ValueError(f"not a valid {cmd.letter} reply: {e.problem}") from None
    if cmd.letter == "T" and decoded[0] != vals[0]:
        raise ValueError(f"turret reply must start with the integer id, got {vals[0]!r}")
    return out
