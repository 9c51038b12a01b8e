"""Line time of the serial protocol, and the plan of a deploy step that fits its period (no I/O).

A UART sends a character as a start bit, the data bits, a parity bit if any, and the stop bits:
8N2 is 11 bits, so 9600 baud carries 873 characters a second (1.146 ms each). The protocol is a
strict conversation (command, then reply), so an exchange costs its command's and its reply's
characters one after the other, plus the turnaround of robot and host.

One deploy step must exchange N, O (every detector reads all 16 inputs) and D; it would also like
the encoders (H, for odometry) and a read-back of the speed it commanded (E, which catches a D
garbled on its way to the robot, since the protocol has no check sum). ``plan_step`` costs each
exchange at its longest (every field at its widest) and decides: everything every step; or H and
E on alternate steps; or a longer period; or, with ``keep_period``, a refusal naming the fix.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..errors import InputError
from ..robot import profile

TURNAROUND_S = 0.002   # per exchange: the robot parsing a command, the host waking on a reply
HOST_S = 0.005         # per step: the program, the log, the fake robot's tracker
PERIOD_GRAIN_S = 0.01  # a lengthened period is rounded up to this
KHEPERA_BAUDS = (9600, 19200, 38400)   # the Khepera I's jumper settings


def bits_per_char(bytesize: int, parity: str, stopbits: int) -> int:
    return 1 + bytesize + (parity != "N") + stopbits


def char_time_s(baud: int) -> float:
    """Seconds one character takes on the line at ``baud`` with the profile's framing."""
    p = profile()
    return bits_per_char(p.bytesize, p.parity, p.stopbits) / baud


def _width(bound: int) -> int:
    return max(len(str(bound)), len(str(-bound)))


def exchange_chars(seconds: float) -> dict[str, int]:
    """The longest each step exchange can be, command and reply, in characters. Fields at their
    widest: proximity up to its 1023, light up to the profile's maximum, wheel speeds up to the
    program's command range, counters up to what the wheels can turn in ``seconds``."""
    p = profile()
    wheel = _width(p.command_max_units)
    counter = _width(math.ceil(p.command_max_units * 100 * seconds))  # pulses per 10 ms
    n = len(p.sensor_names)
    reply = lambda *w: 1 + sum(1 + x for x in w) + 2   # noqa: E731 - letter, ,fields, CR LF
    return {"N": 2 + reply(*[len(str(p.prox_max))] * n),
            "O": 2 + reply(*[len(str(p.light_max))] * n),
            "D": 1 + 2 * (1 + wheel) + 1 + reply(),
            "E": 2 + reply(wheel, wheel),
            "H": 2 + reply(counter, counter)}


@dataclass(frozen=True)
class StepPlan:
    """What deploy does each step. ``step_s`` is the worst step (line time and turnarounds);
    H is read when ``step % encoders_every == 0``, E when ``step % check_every == check_every - 1``."""

    baud: int
    asked_period_s: float
    period_s: float
    char_ms: float
    step_s: float
    encoders_every: int
    check_every: int

    def encoders_at(self, step: int) -> bool:
        return step % self.encoders_every == 0

    def check_at(self, step: int) -> bool:
        return step % self.check_every == self.check_every - 1

    @property
    def needed(self) -> bool:
        return self.period_s != self.asked_period_s or self.encoders_every > 1

    def describe(self) -> str:
        head = (f"link plan at {self.baud} baud ({self.char_ms:.3f} ms a character): a step costs "
                f"at most {self.step_s * 1e3:.0f} ms")
        if self.period_s != self.asked_period_s:
            head += (f"; {self.asked_period_s:g} s cannot hold it, running at {self.period_s:g} s "
                     f"(check the program with simulate --period {self.period_s:g})")
        else:
            head += f" of the {self.period_s:g} s period"
        if self.encoders_every > 1:
            return head + "; encoders (H) and speed check (E) on alternate steps"
        return head + "; encoders (H) and speed check (E) every step, no plan needed"

    def as_dict(self) -> dict:
        return asdict(self)


def plan_step(period_s: float, baud: int, seconds: float, keep_period: bool = False) -> StepPlan:
    """The plan of one deploy step at ``baud``; raises ``InputError`` if ``period_s`` cannot hold
    N, O, D and one of H or E and ``keep_period`` forbids a longer one."""
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0):
        raise InputError("--period", f"must be seconds > 0, got {period_s!r}")
    c = char_time_s(baud)
    t = {k: v * c + TURNAROUND_S for k, v in exchange_chars(seconds).items()}
    base = t["N"] + t["O"] + t["D"] + HOST_S
    both, one = base + t["H"] + t["E"], base + max(t["H"], t["E"])
    period = float(period_s)
    if one > period:
        fix = round(math.ceil(one / PERIOD_GRAIN_S - 1e-9) * PERIOD_GRAIN_S, 6)
        if keep_period:
            faster = [b for b in KHEPERA_BAUDS if b > baud and _fits(period, b, seconds)]
            alt = f"--baud {faster[0]} (the robot's jumper too) or " if faster else ""
            raise InputError("--period", f"{period:g} s cannot hold a step at {baud} baud (N, O, D "
                             f"and one of H or E take up to {one * 1e3:.0f} ms of line time); "
                             f"use {alt}--period {fix:g}")
        period = fix
    every = 1 if both <= period else 2
    return StepPlan(baud, float(period_s), period, round(c * 1e3, 4),
                    both if every == 1 else one, every, every)


def _fits(period_s: float, baud: int, seconds: float) -> bool:
    """Whether ``period_s`` holds every exchange every step at ``baud``."""
    return plan_step(period_s, baud, seconds).needed is False
