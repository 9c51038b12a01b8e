"""What an evolution is set to do: the paper's parameters by default, each checked when made."""

from __future__ import annotations

from dataclasses import dataclass

from ..control.program import MAX_DEPTH
from ..errors import InputError
from ..sim.envelope import Envelope
from ..tasks import TASKS

FUNCTION_SETS = ("fixed", "coevolve")   # the perceptrons: the trained ones, or each individual's

VALIDATION_TRIALS = 20   # champion selection scores its candidates on this many unseen lives

# what a run varies between lives: lamp layouts (every generation), the robot (every life), both
VARY = ("none", "lamps", "robot", "lamps,robot")


def vary_option(text: str) -> str:
    """``--vary``: none, or lamps and robot in either order, comma-separated."""
    parts = {p.strip() for p in text.split(",")}
    known = parts <= {"lamps", "robot"}
    joined = ",".join(w for w in ("lamps", "robot") if w in parts) if known else text
    if joined not in VARY:
        raise InputError("--vary", f"{text!r} is not none, lamps, robot or lamps,robot")
    return joined


def varies(vary: str, what: str) -> bool:
    """Whether a ``--vary`` value (``vary_option``'s) varies ``what``: lamps or robot."""
    return what in vary.split(",")


@dataclass(frozen=True)
class Settings:
    population: int = 100
    generations: int = 100
    steps: int = 2000
    seed: int = 0
    period_s: float = 0.1
    keep: float = 0.5            # the best half are the parents ...
    reproduction: float = 0.1    # ... drawn uniformly for these operators
    crossover: float = 0.8
    mutation: float = 0.1
    max_depth: int = MAX_DEPTH
    init_min_depth: int = 2
    init_max_depth: int = 6
    task: str = "lamps"          # what a life is scored on (khepera_s2r.tasks)
    vary: str = "none"           # "lamps": a new lamp layout every generation; "robot": the
                                 # envelope below, a robot of its own every life
    trials: int = 1              # lives per program per generation; fitness is their mean
    validate_dynamic: int = 0    # of the champion's validation lives, this many also lived in
                                 # the dynamic mode (the other physics), their fitness in the mean
    collision_price: float | None = None   # hits a collision costs in the lamp fitness; None:
                                           # the paper's w1 = 1 (10/steps of a hit)
    function_set: str = "fixed"  # or "coevolve": every individual its own perceptrons, varied
                                 # with its program (``evolve.function_set``)
    # the envelope's half-widths (``sim.envelope``), from hardware/envelope.toml with --vary robot
    envelope_speed: float = 0.0
    envelope_asymmetry: float = 0.0
    envelope_proximity_gain: float = 0.0
    envelope_light_gain: float = 0.0
    envelope_noise: float = 0.0
    envelope_period: float = 0.0
    envelope_latency_s: float = 0.0
    envelope_slide: float = 0.0
    envelope_friction: float = 0.0

    def __post_init__(self):
        for name, lo in (("population", 2), ("generations", 1), ("steps", 1), ("seed", 0),
                         ("trials", 1)):
            if getattr(self, name) < lo:
                raise InputError("settings", f"must be at least {lo}", name)
        if not 0 < self.period_s < float("inf"):
            raise InputError("settings", "must be a positive number of seconds", "period_s")
        if self.vary not in VARY:
            raise InputError("--vary", f"{self.vary!r} is not one of {', '.join(VARY)}")
        if not 0 <= self.validate_dynamic <= VALIDATION_TRIALS:
            raise InputError("--validate-dynamic", f"must be in 0..{VALIDATION_TRIALS} (the "
                             "validation lives)")
        if abs(self.reproduction + self.crossover + self.mutation - 1.0) > 1e-9:
            raise InputError("settings", "reproduction + crossover + mutation must add up to 1")
        if not 0 < self.keep <= 1:
            raise InputError("settings", "must be in (0, 1]", "keep")
        if self.task not in TASKS:
            raise InputError("settings", f"{self.task!r} is not one of {', '.join(TASKS)}", "task")
        if self.collision_price is not None:
            if not 0 <= self.collision_price <= 10:
                raise InputError("--collision-price", "must be a number of hits in 0..10")
            if self.task != "lamps":
                raise InputError("--collision-price", f"prices the lamp task's collisions; "
                                 f"{self.task} has its own")
        if self.function_set not in FUNCTION_SETS:
            raise InputError("--function-set", f"{self.function_set!r} is not one of "
                             f"{', '.join(FUNCTION_SETS)}")
        if self.varies("lamps") and self.task != "lamps":   # layouts of lamps: the lamp task's
            raise InputError("--vary", f"lamps varies the lamp task's arena, not {self.task}'s")
        widths = self.envelope_widths
        if not all(0 <= w <= 10 for w in widths):
            raise InputError("settings", "envelope half-widths must be in 0..10")
        if any(widths) != self.varies("robot"):
            raise InputError("--vary", "robot needs an envelope that varies something (see "
                             "hardware/envelope.toml)" if self.varies("robot") else
                             "an envelope is used only with --vary robot")

    def varies(self, what: str) -> bool:
        return varies(self.vary, what)

    @property
    def envelope_widths(self) -> tuple[float, ...]:
        return tuple(getattr(self, f"envelope_{k}") for k in Envelope._fields)

    @property
    def envelope(self) -> Envelope | None:
        """The robots every life is drawn from (--vary robot), or None: the profile's robot."""
        return Envelope(*self.envelope_widths) if self.varies("robot") else None
