"""What a real cable does to a deploy on the fake robot: dropped and corrupted bytes and a 2 s
stall do not end it (and the README's reliability table, slow), a link silent for 5 s ends it
with exit 3 and a shorter silence does not, and a step that overruns the period under added
latency is warned about. ``url`` and ``run_cli`` here are the command's defaults (the fake at
the arena's centre with its line's time on); ``run_faulty_deploy`` brings its own."""

from __future__ import annotations

import json
from functools import partial

import numpy as np
import pytest

import deploy_helpers
from deploy_helpers import centre_url as url
from deploy_helpers import LIGHT_SEEKER, run_faulty_deploy, step_times
from khepera_s2r.errors import LinkError
from khepera_s2r.logbook.reader import read_log

LINK_TIMEOUT_S = 5.0    # the README: "only a link silent for 5 s ... ends the run"


run_cli = partial(deploy_helpers.run_cli, timeout=90)


def seconds_since_first_step(log, t_ns) -> float:
    return (t_ns - log.steps[0]["t_ns"]) / 1e9


# --- line faults and a stall ---------------------------------------------------------------------

def test_line_faults_and_a_stall_do_not_end_the_run(tmp_path, wall_follower):
    log, steps, errors, _ = run_faulty_deploy(tmp_path, wall_follower, 8, 2)
    # 6 s outside the stall: most of those 60 periods complete (a torn reply costs a timeout)
    assert steps >= 25
    assert all(e["text"].startswith(("link: ", "encoders: ", "tracker: ", "speed check: "))
               for e in errors)
    link = log.steps[-1]["link"]
    assert link["retries"] > 10 and link["errors"] >= link["retries"]


# The README's reliability table: (drop, corrupt, direction, baud or None for no line time) and
# what the one measured run gave: the fraction of the periods that completed a step, retries, bad
# replies, speed repairs, the worst gap between steps outside the stall (s). The faults are seeded
# but when a reply is lost depends on timing: held within RELIABILITY_TOLERANCE of the fraction,
# a quarter of the retries and bad replies (three Poisson standard errors at least), and 0.5 s of
# the gap.
RELIABILITY = [(0.01, 0.01, "in", None, (0.72, 833, 858, 11, 0.85)),
               (0.005, 0.005, "in", None, (0.87, 462, 474, 15, 0.62)),
               (0.0, 0.01, "both", 9600, (0.73, 436, 473, 0, 0.61)),
               (0.01, 0.01, "both", 9600, (0.56, 528, 561, 13, 1.22))]
RELIABILITY_TOLERANCE = 0.10


def count_tolerance(n: int) -> float:
    return max(0.25 * n, 3 * np.sqrt(n), 2)


@pytest.mark.slow
@pytest.mark.parametrize("drop,corrupt,direction,baud,readme", RELIABILITY)
def test_a_60_s_deploy_with_line_faults_and_a_stall(request, side_by_side, drop, corrupt,
                                                    direction, baud, readme):
    """The README's reliability figures (``pytest -m slow -s`` prints them), each deploy lived
    beside the other 60-s deploys."""
    log, steps, errors, out = side_by_side[request.node.nodeid].result()
    link = log.steps[-1]["link"]
    unknown = sum(s["true_pose"] is None for s in log.steps)
    worst = max(s["link"]["latency_ms_max"] for s in log.steps)
    gaps = np.diff(step_times(log))
    overruns = int(out.splitlines()[-1].split()[4])
    periods = round(60 / json.loads(log.metadata["period_s"]))
    print(f"\n60 s deploy, {drop:.1%} drop + {corrupt:.1%} corruption ({direction}), "
          f"{baud or 'no line time'}, 2 s stall at 2 s: {steps} of {periods} periods completed "
          f"({steps / periods:.0%}), {overruns} overran; {link['round_trips']} round trips, "
          f"{link['retries']} retries, {link['errors']} bad replies, {link['speed_checks']} speed "
          f"checks, {link['repairs']} repairs, line use {link['line_use']:.0%}; {len(errors)} "
          f"error events (failed steps or looks); worst answered round trip {worst:.1f} ms; "
          f"longest gap between steps {gaps.max():.2f} s, outside the stall "
          f"{np.sort(gaps)[-2]:.2f} s; {unknown} steps without a tracker pose")
    completed, retries, bad, _, gap = readme
    assert steps / periods == pytest.approx(completed, abs=RELIABILITY_TOLERANCE)
    assert abs(link["retries"] - retries) <= count_tolerance(retries)
    assert abs(link["errors"] - bad) <= count_tolerance(bad)
    assert abs(np.sort(gaps)[-2] - gap) <= 0.5
    assert link["speed_checks"] >= steps / 2 - 1
    # the repairs are printed, not held: whether a dropped byte is a digit of a D that still
    # parses is chance and timing (0 and 10 in two runs of the fourth row, the README's 13);
    # that every such D is found is test_linetime's
    # test_a_wrong_speed_on_the_robot_is_caught_and_repaired


# --- silence ---------------------------------------------------------------------------------------

def test_a_link_silent_for_5_s_ends_the_deploy_with_exit_3(tmp_path):
    log_path = tmp_path / "silent.mcap"
    r = run_cli("deploy", LIGHT_SEEKER, "--port", url(stall_at=1.5, stall_for=60),
                "--seconds", 30, "--log", log_path)
    assert r.returncode == 3 == LinkError.exit_code, r.stderr
    # stdout may carry an overrun warning on a loaded machine, but no closing line
    assert not any(ln.startswith("deploy ") for ln in r.stdout.splitlines())
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("khepera-s2r: error: ") and "nothing answered for 5 s" in r.stderr
    log = read_log(log_path)                       # closed and readable, every step kept
    assert not log.truncated and len(log.steps) >= 8
    assert log.events[-1]["level"] == "FATAL"
    silent = (seconds_since_first_step(log, log.events[-1]["t_ns"])
              - seconds_since_first_step(log, log.steps[-1]["t_ns"]))
    # it gives up at the first failed exchange after 5 s: one retried exchange later (4 times
    # the 0.25 s timeout), plus a period and slack for a loaded machine
    assert LINK_TIMEOUT_S <= silent <= LINK_TIMEOUT_S + 2.0, silent


def test_a_silence_shorter_than_5_s_is_ridden_out(tmp_path):
    log_path = tmp_path / "stall.mcap"
    r = run_cli("deploy", LIGHT_SEEKER, "--port", url(stall_at=1.0, stall_for=3.5),
                "--seconds", 6, "--log", log_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1].startswith("deploy finished: ")
    log = read_log(log_path)
    t = np.array([seconds_since_first_step(log, s["t_ns"]) for s in log.steps])
    gaps = np.diff(t)
    assert 3.0 < gaps.max() < LINK_TIMEOUT_S      # the stall, survived
    assert (t > t[np.argmax(gaps) + 1] - 1e-9).sum() >= 5   # and steps went on after it


# --- period overruns -------------------------------------------------------------------------------

def test_a_step_that_overruns_the_period_is_warned_about(tmp_path):
    """50 ms added to every reply: a step's five exchanges (N, O, D, H and the tracker) take
    about 250 ms, so every 100 ms period overruns."""
    log_path = tmp_path / "slow.mcap"
    r = run_cli("deploy", LIGHT_SEEKER, "--port", url(latency=0.05), "--seconds", 3,
                "--log", log_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    warned = [ln for ln in lines if ln.startswith("warning: ") and "overrun" in ln]
    assert warned, r.stdout
    done = lines[-1].split()          # deploy finished: N steps, M period overruns, ...
    steps, overruns = int(done[2]), int(done[4])
    assert 5 <= steps <= 14 and overruns >= steps - 1
    log = read_log(log_path)
    logged = [e for e in log.events if e["level"] == "WARNING" and "overrun" in e["text"]]
    assert len(logged) == len(warned) >= 1
