"""Perceptron training: ground-truth labels, the delta rule, the fitted thresholds, the held-out
report, the dark-room promise on ITF, and train-perceptrons' files (--force, no overwrite, the
committed default rebuilt bit for bit except its provenance)."""

import json

import numpy as np
import pytest

from kernel_inputs import RNG
from khepera_s2r.control.perceptron import Detectors, default_path, inputs, load_detectors
from khepera_s2r.control.program import Program
from khepera_s2r.jobs import train as train_job
from khepera_s2r.jobs.train import delta_rule, detection_report, fit_thresholds, labels, train
from khepera_s2r.paths import ROOT
from khepera_s2r.sim.arena import arena_toml, load_arena
from khepera_s2r.sim.world import World

PAPER = load_arena("paper")   # lamps at (0.15, 0.85) and (0.85, 0.15)
ITL, ITR, ITF, ITB = 4, 5, 6, 7


def _labels(poses, arena=PAPER):
    w = World(arena, len(poses))
    w.reset(np.array(poses, float), np.random.SeedSequence(0).spawn(len(poses)))
    t = labels(w)
    w.close()
    return t


def test_labels_are_ground_truth_sectors_and_ranges():
    t = _labels([(0.35, 0.85, 180),    # lamp 20 cm ahead
                 (0.35, 0.85, 0),      # ... behind
                 (0.35, 0.85, 90),     # ... on the left (bearing +90)
                 (0.35, 0.85, -90),    # ... on the right
                 (0.60, 0.85, 180),    # 45 cm away: beyond the 40 cm target range
                 (0.0375, 0.5, 180),   # body 1 cm from the left wall, facing it
                 (0.5, 0.5, 0)])       # the middle: nothing
    assert t[0, ITF] == 1 and (t[0, [ITL, ITR, ITB]] == -1).all()
    assert t[1, ITB] == 1 and t[2, ITL] == 1 and t[3, ITR] == 1
    assert (t[4, 4:] == -1).all()
    assert t[5, 2] == 1 and t[5, 3] == -1          # IOF, not IOB
    assert (t[6] == -1).all()
    assert (_labels([(0.35, 0.85, 180)], PAPER.with_lamps(False))[0, 4:] == -1).all()


def test_delta_rule_is_widrow_hoff():
    x = np.array([[0.5, 1.0]])
    w = delta_rule(x, np.array([[1.0]]), 1, np.random.default_rng(0), rate=0.1)
    np.testing.assert_allclose(w, [[0.05, 0.1]])              # 0.1 * (1 - 0) * x
    w2 = delta_rule(x, np.array([[1.0]]), 2, np.random.default_rng(0), rate=0.1)
    np.testing.assert_allclose(w2, w + 0.1 * (1 - w @ x[0]) * x)
    # on a linear teacher it converges to the teacher's weights
    rng = np.random.default_rng(1)
    xs = rng.uniform(0, 0.25, (300, 16))
    true = rng.normal(size=(8, 16))
    got = delta_rule(xs, xs @ true.T, 400, rng, rate=0.5)
    np.testing.assert_allclose(got, true, atol=0.05)


def test_fitted_thresholds_trade_misses_against_false_firings():
    o = np.array([[-2.0], [-1.0], [0.5], [1.0], [3.0]])
    t = np.array([[-1], [-1], [1], [1], [1]])
    th = fit_thresholds(o, t)
    assert -1.0 < th[0] < 0.5                          # separable: no error at all
    # missing one positive of three (cost 0.5 x 1/3) is cheaper than firing on one negative of two
    o2 = np.array([[-2.0], [0.0], [0.7], [1.0], [3.0]])
    t2 = np.array([[-1], [1], [-1], [1], [1]])
    assert fit_thresholds(o2, t2)[0] == pytest.approx(0.85)
    # ... but not than firing on one negative of ten
    o3 = np.array([[-v] for v in range(2, 11)] + [[0.0], [0.7], [1.0], [3.0]])
    t3 = np.array([[-1]] * 9 + [[1], [-1], [1], [1]])
    assert -2.0 < fit_thresholds(o3, t3)[0] < 0.0
    det = Detectors(np.array([[1.0, 0.0]] * 8), np.zeros(8))
    rep = detection_report(det, np.array([[1.0, 0], [-1, 0], [1, 0], [-1, 0]]),
                           np.array([[1] * 8, [1] * 8, [-1] * 8, [-1] * 8]), np.array([0.05, 0.15, 0.5, 0.5]))
    assert rep["precision"]["ITF"] == 0.5 and rep["recall"]["ITF"] == 0.5 and rep["accuracy"]["IOL"] == 0.5
    assert rep["recall_by_distance_m"]["ITF"]["0.0-0.1"] == 1.0
    assert rep["recall_by_distance_m"]["ITF"]["0.1-0.2"] == 0.0
    assert rep["recall_by_distance_m"]["ITF"]["0.3-0.4"] is None


def test_itf_fires_on_a_lamp_ahead_within_30_cm_in_the_dark_room():
    """The committed perceptrons: ITF fires on >= 90 % of frames with a lamp ahead (|bearing| <=
    45 degrees) within 30 cm, and target detectors fire on few frames with no lamp in their sector."""
    det = Detectors.load(default_path())
    rng = np.random.default_rng(5)
    geo = PAPER.geometry()
    ahead, n = [], 1000
    while len(ahead) < n:
        lp = PAPER.lamps[rng.integers(2)]
        d, a = rng.uniform(0.03, 0.30), rng.uniform(-np.pi, np.pi)
        x, y = lp.x_m + d * np.cos(a), lp.y_m + d * np.sin(a)
        if geo.signed_distance(np.array([x]), np.array([y]))[0].min() < 0.03:
            continue
        to_lamp = np.degrees(np.arctan2(lp.y_m - y, lp.x_m - x))
        ahead.append((x, y, to_lamp + rng.uniform(-45, 45)))
    w = World(PAPER, n)
    w.reset(np.array(ahead), np.random.SeedSequence(1).spawn(n))
    recall = det.decide(*w.read())[1][:, ITF].mean()
    w.close()
    print(f"\nITF fires on a lamp ahead within 30 cm: {recall:.1%}")
    assert recall >= 0.90
    anywhere = np.column_stack([rng.uniform(0.05, 0.95, n), rng.uniform(0.05, 0.95, n),
                                rng.uniform(-180, 180, n)])
    for room, most in ((PAPER.with_lamps(False), 0.01), (PAPER, 0.08)):
        w = World(room, n)
        w.reset(anywhere, np.random.SeedSequence(2).spawn(n))
        dec, t = det.decide(*w.read())[1], labels(w)
        w.close()
        false = [dec[t[:, k] < 0, k].mean() for k in range(4, 8)]
        print(f"{room.name} lamps {'on' if room.lamps[0].on else 'off'}: false firings ITL ITR ITF ITB "
              + " ".join(f"{v:.1%}" for v in false))
        assert all(dec[t[:, k] < 0, k].mean() <= most for k in range(4, 8)), room.name


def _without_provenance(path):
    data = json.loads(path.read_text())
    assert data.pop("provenance")["created"]
    return data


def test_train_cli_report_force_and_no_overwrite(cli, tmp_path):
    out = tmp_path / "p.json"
    r = cli("train-perceptrons", "--samples", 200, "--epochs", 5, "--out", out)
    assert r.returncode == 0, r.stderr
    assert "precision" in r.stdout and "recall" in r.stdout and "0.2-0.3" in r.stdout
    first = out.read_bytes()
    again = cli("train-perceptrons", "--samples", 200, "--epochs", 5, "--seed", 3, "--out", out)
    assert again.returncode == 2 and len(again.stderr.strip().splitlines()) == 1
    assert "--force" in again.stderr and out.read_bytes() == first      # nothing lost
    forced = cli("train-perceptrons", "--samples", 200, "--epochs", 5, "--out", out, "--force")
    assert forced.returncode == 0
    a = _without_provenance(out)
    rep = a["training"]["held_out"]
    assert set(rep["recall"]) == set(a["detectors"]) and "ITF" in rep["recall_by_distance_m"]
    b = json.loads(first)
    b.pop("provenance")
    assert a == b                                                     # the same file but its time
    lines = [ln for ln in out.read_text().splitlines() if "created" not in ln]
    assert lines == [ln for ln in first.decode().splitlines() if "created" not in ln]
    # without --out: calibration/trained-ARENA-seedS.json, never replaced
    import subprocess
    import sys
    run = [sys.executable, "-m", "khepera_s2r.cli", "train-perceptrons", "--samples", "100", "--epochs", "2"]
    ok = subprocess.run(run, cwd=tmp_path, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "calibration" / "trained-paper-seed0.json").is_file()
    assert subprocess.run(run, cwd=tmp_path, capture_output=True, text=True).returncode == 2


def test_the_committed_default_is_rebuilt_bit_for_bit_but_its_provenance(cli, tmp_path, same_bits):
    """Bit for bit on the README's kind of machine, with any numpy (the floor, 1.24, and the
    newest alike); elsewhere the delta rule's 100 sequential epochs may amplify a last bit."""
    out = tmp_path / "default.json"
    r = cli("train-perceptrons", "--out", out, timeout=300)
    assert r.returncode == 0, r.stderr
    committed = default_path()
    a, b = _without_provenance(out), _without_provenance(committed)
    if same_bits:
        assert a == b
        strip = lambda p: [ln for ln in p.read_text().splitlines()  # noqa: E731
                           if '"created"' not in ln and '"numpy"' not in ln]
        assert strip(out) == strip(committed)
    else:
        assert np.abs(np.array(a["weights"]) - np.array(b["weights"])).max() < 4e-4
        assert np.abs(np.array(a["thresholds"]) - np.array(b["thresholds"])).max() < 1e-5


def test_training_can_start_from_the_perceptrons_a_champion_carries(cli, tmp_path):
    """--start: the delta rule from a perceptron file's weights or a champion.json's (a room's
    retraining, e.g. in a fitted room's arena file); a file of neither is one line."""
    start = Detectors.load(default_path())
    det, _ = train(PAPER, 80, 2, epochs=1, start=start, start_from="x.json")
    zero, _ = train(PAPER, 80, 2, epochs=1)
    assert det.meta["training"]["start"] == "x.json" and "start" not in zero.meta["training"]
    # one epoch from the trained weights stays near them; from zeros it is far from both
    assert np.abs(det.weights - start.weights).max() < np.abs(zero.weights - start.weights).max()
    champion = tmp_path / "champion.json"
    champion.write_text(json.dumps({"program": "MF", "perceptrons": start.to_json()}))
    room = tmp_path / "room.toml"
    room.write_text(arena_toml(load_arena("window"), ["a fitted room"]))
    out = tmp_path / "p.json"
    r = cli("train-perceptrons", "--arena", room, "--start", champion, "--samples", 100,
            "--epochs", 2, "--out", out)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["training"]["start"] == str(champion)
    assert "in arena window" in r.stdout
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"program": "MF", "perceptrons": {"format": "other"}}))
    r = cli("train-perceptrons", "--start", bad, "--samples", 100, "--out", tmp_path / "q.json")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert f"{bad}: perceptrons" in r.stderr and not (tmp_path / "q.json").exists()


def test_training_can_keep_the_seed_a_program_does_best_with(cli, tmp_path):
    """--seeds K --choose-by PROGRAM: K trainings, the one kept under which the program finds
    the most lamps over the choice's 20 lives in the arena (the first seed on ties), with every
    seed's score in the file; --seeds without --choose-by (or the reverse) is one line."""
    out = tmp_path / "p.json"
    seeker = ROOT / "khepera_s2r" / "control" / "programs" / "light_shuttle.sexp"
    r = cli("train-perceptrons", "--samples", 200, "--epochs", 3, "--seed", 5, "--seeds", 3,
            "--choose-by", seeker, "--out", out, timeout=300)
    assert r.returncode == 0, r.stderr
    chosen = json.loads(out.read_text())["training"]["chosen"]
    hits = {int(s): h for s, h in chosen["mean_hits"].items()}
    assert sorted(hits) == [5, 6, 7] and chosen["lives"] == 20 and chosen["assess_seed"] == 1
    best = max(hits.values())
    assert chosen["seed"] == min(s for s, h in hits.items() if h == best)
    assert f"(seed {chosen['seed']})" in r.stdout.splitlines()[0]
    assert train_job.choose(Program.load(seeker), Detectors.load(out), PAPER) == best
    for args in (["--seeds", 3], ["--choose-by", seeker], ["--seeds", 0, "--choose-by", seeker]):
        r = cli("train-perceptrons", "--samples", 50, *args, "--out", tmp_path / "q.json")
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--seeds" in r.stderr
        assert not (tmp_path / "q.json").exists()


@pytest.mark.parametrize("samples", [5, 0])
def test_too_few_samples_is_one_line(cli, tmp_path, samples):
    r = cli("train-perceptrons", "--samples", samples, "--out", tmp_path / "x.json")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.json").exists()


def test_train_returns_the_report_it_stores():
    det, rep = train(PAPER, 80, 2, epochs=3)
    assert det.meta["training"]["held_out"] == rep and rep["frames"] == 16
    assert np.isfinite(det.thresholds).all()


# --- the detectors' kernel, bit for bit with numpy ------------------------------------------------

def test_detector_outputs_and_masks_are_the_running_sum():
    det = load_detectors()
    prox, light = RNG.integers(0, 1024, (400, 8)), RNG.integers(0, 526, (400, 8))
    prox[:50] = 0
    x = inputs(prox, light)
    o = 0.0 + x[:, :1] * det.weights[:, 0]
    for k in range(1, 16):
        o = o + x[:, k:k + 1] * det.weights[:, k]
    assert np.array_equal(det.outputs(x), o)
    bits = (o > det.thresholds) * (1 << np.arange(8))
    assert np.array_equal(det.masks(prox, light), bits.sum(axis=1))
