"""``khepera-s2r evolve``: a fresh evolution with the options given (the defaults for the rest), or
one resumed from its folder with its checkpoint's settings (options given override them); the
generational loop is the ``evolve`` package, the run and its results folder ``jobs.evolution``.
``text`` names the champion, how it was chosen, and its held-out measure."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..control.perceptron import Detectors, load_detectors
from ..errors import InputError
from ..evolve.checkpoint import resume_settings
from ..evolve.settings import Settings, varies, vary_option
from ..files import claim_folder
from ..live import serving
from ..sim.arena import Arena, load_arena
from ..sim.envelope import Envelope, load_envelope
from ..tasks import TASKS
from .evolution import run as evolve


@dataclass(frozen=True)
class Plan:
    """What an evolution will run: its settings, world and detectors, its folder."""

    settings: Settings
    arena: Arena
    detectors: Detectors
    out: Path
    resume: bool


@dataclass(frozen=True)
class Evolved:
    champion: dict       # champion.json's content
    settings: Settings
    out: Path


# What a fresh ``evolve`` of the lamp task runs when not given ``--vary``: robots and lamp
# layouts that differ life by life, the champion chosen partly in the dynamic mode, so that the
# first command a user runs evolves a champion that keeps its hits in the other physics, at a slow
# link's period and on other robots (docs/reality-gap.md). ``--vary none`` is the paper's exact
# run. ``Settings``' own defaults stay the paper's: every other caller (bench, the tests) means
# the paper unless it says otherwise.
TRANSFER_DEFAULT = {"vary": "lamps,robot", "validate_dynamic": 4}


def cli_defaults(given: dict) -> dict:
    """``given`` with ``TRANSFER_DEFAULT`` for a fresh run of the lamp task that leaves out
    ``vary`` (a ``validate_dynamic`` given is kept); a ``vary`` given means what it always has."""
    if given.get("task", "lamps") != "lamps" or "vary" in given:
        return given
    return TRANSFER_DEFAULT | given


def with_envelope(given: dict, envelope: str | None = None, resume: bool = False) -> dict:
    """The ``Settings`` fields given, ``--vary`` checked, and with --vary robot (or an
    ``envelope`` file given to a resume) the envelope's half-widths."""
    given = dict(given)
    if "vary" in given:
        given["vary"] = vary_option(given["vary"])
    robot = varies(given.get("vary", ""), "robot")
    if envelope is not None and not resume and not robot:
        raise InputError("--envelope", "is the envelope of --vary robot; give that too")
    if envelope is not None or (robot and not resume):
        given.update(zip((f"envelope_{k}" for k in Envelope._fields), load_envelope(envelope)))
    return given


def plan(given: dict, arena_name: str | None = None, perceptrons=None, out=None,
         resume=None, envelope: str | None = None) -> Plan:
    """``given``: the ``Settings`` fields the user set (a resumed run takes the rest from its
    checkpoint in ``resume``, a fresh one the defaults). ``envelope``: the file of a fresh
    ``--vary robot`` run's half-widths (default hardware/envelope.toml); a resumed run keeps its
    checkpoint's unless one is given. A fresh run of the lamp task without ``vary`` takes
    ``TRANSFER_DEFAULT``."""
    if not resume:
        given = cli_defaults(given)
    given = with_envelope(given, envelope, resume=bool(resume))
    if resume:
        if out:
            raise InputError("--out", "give --resume DIR or --out DIR, not both")
        folder = claim_folder(resume)
        settings, arena, det = resume_settings(folder, given, arena_name, perceptrons)
    else:
        settings = Settings(**given)
        arena = load_arena(arena_name or "paper")
        det = Detectors.carried(perceptrons) if perceptrons else load_detectors()
        name = "evolve" if settings.task == "lamps" else settings.task
        folder = Path(out or f"runs/{name}-seed{settings.seed}")
    return Plan(settings, arena, det, folder, bool(resume))


def run(given: dict, arena_name: str | None = None, perceptrons=None, out=None, resume=None,
        workers: int = 1, scheduler: str | None = None, progress: bool = True,
        live_address: str | None = None, envelope: str | None = None) -> Evolved:
    """The evolution ``plan`` makes, served live at ``live_address`` if given."""
    p = plan(given, arena_name, perceptrons, out, resume, envelope)
    with serving(live_address) as live:
        champ = evolve(p.settings, p.arena, p.detectors, p.out, workers, scheduler,
                       resume=p.resume, progress=progress, live=live)
    return Evolved(champ, p.settings, p.out)


def _count(x) -> str:
    """A life's count, or (a float) the validation lives' mean."""
    return f"{x:.2f}" if isinstance(x, float) else str(x)


def text(e: Evolved) -> str:
    champ, score = e.champion, TASKS[e.settings.task].score_name
    # the last generation's best, scored where that generation lived (or on the validation
    # layouts): a start no program finds a lamp from gives even the elite 0 hits; the held-out
    # line is its measure
    g = champ["generation"]
    lives = "validation layouts" if e.settings.varies("lamps") else "validation lives"
    where = (f"chosen after generation {g}, on the {lives}" if "validation" in champ
             else f"the best of generation {g}; in that generation's "
             + ("life" if e.settings.trials == 1 else f"{e.settings.trials} lives"))
    lines = [f"champion ({where}: fitness {champ['fitness']:.4f}, {_count(champ[score])} {score}, "
             f"{_count(champ['collisions'])} collisions):", f"  {champ['program']}"]
    h = champ["held_out"]
    if "validation" in champ:
        v = champ["validation"]
        lines.append(f"chosen from {v['candidates']} programs on {v['trials']} {lives}: "
                     f"mean {score} {v['mean_' + score]:.2f}" + (
                         f"; {v['dynamic_trials']} of them in the dynamic mode: mean {score} "
                         f"{v['dynamic_mean_' + score]:.2f}" if "dynamic_trials" in v else ""))
    new = "".join(f", {what}" for key, what in (("layouts", "new lamp layouts"),
                                               ("robots", "robots from the envelope")) if key in h)
    lines.append(f"held-out ({h['trials']} trials{new}): "
                 f"mean {score} {h['mean_' + score]:.2f}, mean collisions {h['mean_collisions']:.2f}")
    lines.append(f"results in {e.out}/")
    return "\n".join(lines)
