"""``khepera-s2r assess``: the programs on held-out lives against random programs (with detectors
silenced if asked, and the paper's Figure 8 as a picture), or, with ``transfer``, the same lives in
the kinematic mode, the dynamic mode and at the 9600-baud deploy plan's period; the measures are
``evolve.assess``. ``text`` is the table."""

from __future__ import annotations

import os

from ..control.perceptron import load_detectors, program_detectors
from ..control.program import Program
from ..errors import InputError
from ..evolve.assess import assessment, assessment_text, distance_plot, transfer, transfer_text
from ..evolve.settings import varies, vary_option
from ..files import claim
from ..sim.arena import load_arena
from ..sim.envelope import load_envelope


def run(program_files: list[str], arena_name: str = "paper", steps: int = 2000,
        trials: int = 20, random: int | None = None, seed: int = 0, vary: str = "none",
        silence: list[str] = (), mode: str | None = None, period_s: float = 0.1,
        as_transfer: bool = False, plots=None, workers: int = 1, perceptrons=None,
        calibration=None, task: str = "lamps", overwrite: bool = False,
        envelope: str | None = None) -> dict:
    """The assessment (or the transfer comparison) as plain data; ``envelope``: the file of
    --vary robot's half-widths (default hardware/envelope.toml)."""
    vary = vary_option(vary)
    if varies(vary, "lamps") and task != "lamps":
        raise InputError("--vary", f"lamps varies the lamp task's arena, not {task}'s")
    if envelope is not None and not varies(vary, "robot"):
        raise InputError("--envelope", "is the envelope of --vary robot; give that too")
    robots = load_envelope(envelope) if varies(vary, "robot") else None
    if as_transfer:   # it lives each program in its own three worlds, and only the programs
        for flag, given in (("--mode", mode is not None), ("--random", random is not None),
                            ("--silence", silence), ("--plots", plots)):
            if given:
                raise InputError("--transfer", f"compares the modes and periods itself; leave out {flag}")
    det = load_detectors(perceptrons, calibration)
    for kind in silence:
        det.silenced(kind)   # a bad kind fails before any life is lived
    programs, arena = [Program.load(p) for p in program_files], load_arena(arena_name)
    own = [program_detectors(p, perceptrons, calibration) for p in program_files]
    if as_transfer:
        return transfer(programs, list(program_files), det, arena, steps, seed, trials, workers,
                        vary, period_s, task, robots, own)
    if plots:
        claim(os.path.join(plots, "distance.png"), overwrite)
    mode = mode or "kinematic"
    # random programs by the hundred in the dynamic mode would cost minutes: none unless asked
    n_random = random if random is not None else (100 if mode == "kinematic" else 0)
    result = assessment(programs, list(program_files), det, arena, steps, seed, trials, n_random,
                        workers, vary, tuple(dict.fromkeys(silence)), period_s, task, mode, robots,
                        own)
    if plots:
        result["plots"] = distance_plot(result, plots, overwrite)
    return result


def text(result: dict) -> str:
    return transfer_text(result) if "worlds" in result else assessment_text(result)
