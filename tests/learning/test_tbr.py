"""TBR-Evolution, its geometry and its baselines, on the analytic simulator of test_tbr_fakes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.errors import ConfigurationError
from learning import mapfile
from learning.metrics import in_roi
from learning.per_target import kmeans_targets, per_target_controls, transferability_reference
from learning.reality_check import evaluation_regions, reality_check, select_for_test
from learning.repertoire import Repertoire
from learning.tasks import orientation_error
from learning.tbr import Individuals, TBRConfig, TBREvolution, run_variant
from tests.learning.test_tbr_fakes import FakeEndpointSim, FakeGapRobot, arc

# --- geometry --------------------------------------------------------------------------------------------


def test_a_body_following_a_circle_has_no_orientation_error():
    # the quality TBR optimises, against an independent reference: integrate constant speed and turn
    # rate, forwards and backwards; the final yaw is then exactly the desired one
    speed = np.array([0.2, -0.15, 0.1, 0.05, -0.3])
    turn = np.array([0.3, -0.4, 1e-12, -0.8, 0.2])
    end = arc(speed, turn, 3.0)
    assert np.allclose(orientation_error(end, turn * 3.0), 0.0, atol=1e-9)
    assert np.allclose(orientation_error(end, turn * 3.0 + 0.2), 0.2)


def test_thirty_test_regions_and_kmeans_targets():
    ang = np.radians(np.linspace(-50, 50, 5))
    arcs = np.array([0.27, 0.4, 0.53])
    pts = []
    for side in (1, -1):
        for a in ang:
            for s in arcs:  # points on straight-ish chords: chord = arc * sin(phi) / phi
                phi = abs(a)
                chord = s * (math.sin(phi) / phi if phi else 1.0)
                pts.append([side * chord * math.cos(a), chord * math.sin(a)])
    regions = evaluation_regions(np.array(pts))
    assert sorted(regions.tolist()) == list(range(30))
    assert evaluation_regions(np.array([[0.1, 0.0]]))[0] == -1  # closer than 0.2 m
    t = kmeans_targets(12, seed=0)
    assert t.shape == (12, 2) and in_roi(t).all()
    assert (t[:, 0] > 0).any() and (t[:, 0] < 0).any()


# --- archive management (hand cases) ----------------------------------------------------------------------


def _ind(endpoints, yaw=None, valid=None) -> Individuals:
    e = np.asarray(endpoints, dtype=float)
    n = len(e)
    return Individuals(np.arange(n * 24, dtype=float).reshape(n, 24), e,
                       np.zeros(n) if yaw is None else np.asarray(yaw, dtype=float),
                       np.zeros((n, 6), dtype=bool), np.ones(n, dtype=bool) if valid is None else np.asarray(valid))


def _algo(**kw) -> TBREvolution:
    return TBREvolution(FakeEndpointSim(), TBRConfig(k=2, rho=0.05, transferability=False, **kw))


def test_novel_controllers_enter_the_archive_and_close_ones_replace_by_quality():
    algo = _algo()
    archive = _ind([[0.3, 0.0]], yaw=[0.3])  # poorly oriented
    merged = _ind([[0.31, 0.0], [1.0, 0.0], [0.3, 0.01], [0.31, 0.0]], yaw=[0.0, 0.0, 0.5, 0.0],
                  valid=[True, True, True, False])
    new, t = algo.manage_archive(archive, np.zeros(1), merged, np.arange(4), np.zeros(4))
    # row 0 is close (not novel) and better oriented: replaces the archived one; row 1 is far: added;
    # row 2 is close but worse oriented than row 0 now archived: ignored; row 3 is invalid: ignored
    assert len(new) == 2
    assert np.allclose(new.endpoint, [[0.31, 0.0], [1.0, 0.0]])
    assert np.array_equal(new.params[0], merged.params[0])
    assert len(t) == 2


def test_add_only_archive_never_replaces():
    algo = _algo(archive_replacement=False)
    archive = _ind([[0.3, 0.0]], yaw=[0.3])
    merged = _ind([[0.31, 0.0], [0.3, 0.0]], yaw=[0.0, 0.0])
    new, _ = algo.manage_archive(archive, np.zeros(1), merged, np.arange(2), np.zeros(2))
    assert len(new) == 1 and new.yaw[0] == 0.3


def test_transferability_takes_priority_below_tau():
    algo = TBREvolution(FakeEndpointSim(), TBRConfig(k=2, rho=0.05, tau=0.10), FakeGapRobot())
    archive = _ind([[0.3, 0.0]], yaw=[0.3])
    # better quality but predicted 20 cm from reality (below tau) and less transferable: kept out
    merged = _ind([[0.31, 0.0], [0.3, 0.0]], yaw=[0.0, 0.0])
    new, t = algo.manage_archive(archive, np.array([-0.05]), merged, np.arange(1), np.array([-0.2, -0.2]))
    assert new.yaw[0] == 0.3
    # worse quality but more transferable than the archived one: replaces it
    merged = _ind([[0.31, 0.0], [0.3, 0.0]], yaw=[0.6, 0.0])
    new, t = algo.manage_archive(archive, np.array([-0.3]), merged, np.arange(1), np.array([-0.2, -0.2]))
    assert new.yaw[0] == 0.6 and t[0] == -0.2


def test_objectives_rank_by_neighbourhood():
    algo = _algo(objectives=("novelty", "quality"))
    merged = _ind([[0.0, 0.0], [0.01, 0.0], [0.5, 0.0]], yaw=[0.0, 0.2, 0.0], valid=[True, True, False])
    f = algo.objectives(merged, np.zeros(3), _ind(np.zeros((0, 2))), np.zeros(0))
    # two valid points: each one's only neighbour is the other (k = 2 shrinks to 1)
    assert np.allclose(f[:2, 0], 0.01)
    assert f[0, 1] == 0 and f[1, 1] == -1  # row 1 is worse oriented than its neighbour
    assert f[2].tolist() == [0.0, -3.0]  # invalid: worst


def test_transferability_needs_a_robot():
    with pytest.raises(ConfigurationError):
        TBREvolution(FakeEndpointSim(), TBRConfig())


# --- whole runs -------------------------------------------------------------------------------------------


def test_a_run_counts_evaluations_and_is_reproducible():
    sim = FakeEndpointSim()
    cfg = dict(pop_size=20, generations=10, seed=3)
    a = run_variant("tbr-sim", sim, **cfg)
    b = run_variant("tbr-sim", FakeEndpointSim(), **cfg)
    assert a.evaluations == sim.evaluations == 20 * 11
    assert np.array_equal(a.repertoire.params, b.repertoire.params)
    assert len(a.repertoire) > 5


def test_tbr_orients_better_than_novelty_search():
    cfg = dict(pop_size=30, generations=60, seed=1, rho=0.04)
    tbr = run_variant("tbr-sim", FakeEndpointSim(), **cfg).repertoire
    ns = run_variant("ns", FakeEndpointSim(), **cfg).repertoire
    assert np.degrees(tbr.orientation_error).mean() < 0.5 * np.degrees(ns.orientation_error).mean()


def test_transfers_follow_the_schedule_and_teach_the_gap():
    robot = FakeGapRobot()
    algo = TBREvolution(FakeEndpointSim(), TBRConfig(pop_size=30, generations=60, transfer_every=5, seed=2),
                        robot)
    res = algo.run(record_every=20)
    assert robot.runs == 12 == res.transferability.count == len(res.repertoire.transfers["score"])
    assert [h.transfers for h in res.history] == [0, 4, 8, 12]
    rep = res.repertoire
    # the model has learned that contact of leg 0 costs transferability
    true_gap = robot.error_of(rep.params)
    assert np.corrcoef(rep.transferability, -true_gap)[0, 1] > 0.8
    # tested "for real": the repertoire's chosen controllers reproduce better than a sim-only repertoire's
    sim_only = run_variant("tbr-sim", FakeEndpointSim(), pop_size=30, generations=60, seed=2).repertoire
    with_t = reality_check(rep, FakeGapRobot())
    without = reality_check(sim_only, FakeGapRobot(), by="quality")
    assert with_t.median_error < without.median_error


def test_repertoire_file_round_trip(tmp_path):
    res = TBREvolution(FakeEndpointSim(), TBRConfig(pop_size=10, generations=10, transfer_every=5),
                       FakeGapRobot()).run()
    path = res.repertoire.save(tmp_path / "rep.npz")
    back = Repertoire.load(path)
    assert np.array_equal(back.params, res.repertoire.params)
    assert np.array_equal(back.transfers["measured"], res.repertoire.transfers["measured"])
    assert back.metadata["config"]["pop_size"] == 10
    assert back.summary()["controllers"] == len(res.repertoire)
    # it is a map file: the map tools read it, and an empty repertoire still writes
    m = mapfile.load(path)
    assert m.metadata["kind"] == "repertoire" and np.allclose(m.descriptors, res.repertoire.endpoints)
    Repertoire(np.zeros((0, 24)), np.zeros((0, 2)), np.zeros(0), np.zeros(0)).save(tmp_path / "empty.npz")
    assert len(Repertoire.load(tmp_path / "empty.npz")) == 0
    with pytest.raises(mapfile.MapFileError):
        Repertoire.load(tmp_path / "missing.npz")


def test_select_for_test_takes_the_best_per_region():
    rep = Repertoire(np.zeros((3, 24)), np.array([[0.4, 0.0], [0.41, 0.0], [-0.4, 0.0]]), np.zeros(3),
                     np.array([-0.2, -0.05, -0.1]))
    assert select_for_test(rep).tolist() == [1, 2]


def test_per_target_controls_reach_their_targets():
    targets = np.array([[0.3, 0.0], [-0.3, 0.05], [0.25, 0.1]])
    res = per_target_controls(FakeEndpointSim(), targets, evaluations=3 * 20 * 31, pop_size=20, seed=0,
                              record_every=10)
    assert res.evaluations == 3 * 20 * 31
    assert len(res.nearest) == 3
    d = np.linalg.norm(res.nearest.endpoints - targets, axis=1)
    assert d.max() < 0.05
    # "orientation" keeps, within 10 cm of each target, the best-oriented controller: never worse
    assert len(res.orientation) <= 3
    assert res.orientation.orientation_error.mean() <= res.nearest.orientation_error.mean() + 1e-12
    assert len(res.history["nearest"]) == 3


def test_the_reference_experiment_learns_one_transferable_controller():
    """Thesis 3.2.4: NSGA-II with the transferability approach for one target. With more transfers T^ knows
    the gap (leg 0's contacts), so the controller it trusts reproduces on the robot."""
    target = np.array([0.25, 0.1])
    errors = {}
    for transfers in (2, 12):
        for seed in range(4):
            robot, sim = FakeGapRobot(), FakeEndpointSim()
            ref = transferability_reference(sim, robot, target, transfers, TBRConfig(pop_size=30, transfer_every=5,
                                                                                   seed=seed))
            assert robot.runs == len(ref.transfers) == transfers
            assert ref.generations == 5 * transfers and ref.evaluations == sim.evaluations == 30 * (ref.generations + 1)
            assert np.isclose(ref.distance, np.linalg.norm(ref.simulated - target))
            true = float(FakeGapRobot().error_of(ref.params[None])[0])
            errors.setdefault(transfers, []).append(true)
            if transfers == 12:
                assert ref.trusted and ref.predicted_error < 0.10 and abs(ref.predicted_error - true) < 0.03
    assert np.median(errors[12]) < 0.5 * np.median(errors[2])
    cfg = TBRConfig(pop_size=30, transfer_every=5, seed=7)
    first, second = (transferability_reference(FakeEndpointSim(), FakeGapRobot(), target, 2, cfg) for _ in range(2))
    assert np.array_equal(first.params, second.params)  # seeded
    with pytest.raises(ValueError, match="at least one transfer"):
        transferability_reference(FakeEndpointSim(), FakeGapRobot(), target, 0, cfg)


def test_a_map_elites_endpoint_map_reads_as_a_repertoire(tmp_path):
    from learning.archive import GridArchive

    archive = GridArchive((51, 35), (-1.0, -0.7), (1.0, 0.7), 24, extra_fields={"yaw": ((), np.float64)})
    e = np.array([[0.3, 0.0], [-0.2, 0.1]])
    archive.add(np.zeros((2, 24)), e, -orientation_error(e, np.array([0.1, 0.0])), {"yaw": np.array([0.1, 0.0])})
    path = mapfile.save(tmp_path / "endpoint.npz", archive, {"task": "hexapod-endpoint"})
    rep = Repertoire.load(path)
    assert len(rep) == 2 and np.allclose(np.sort(rep.yaw), [0.0, 0.1]) and np.all(rep.transferability == 0)
    duty = GridArchive((5,) * 6, (0.0,) * 6, (1.0,) * 6, 36)
    duty.add(np.zeros((1, 36)), np.full((1, 6), 0.5), np.array([0.2]))
    with pytest.raises(ConfigurationError):
        Repertoire.load(mapfile.save(tmp_path / "duty.npz", duty, {}))
