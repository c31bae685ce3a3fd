"""The warp engine (MuJoCo Warp, here on Warp's CPU device) against the CPU engine: the same episodes from
the same parameters, within the agreement the engine promises; its chunking, overflow handling, errors and
map metadata. The first test in a fresh environment compiles the kernels (about 30 s, then cached)."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest

import sim
from sim.bench import AGREEMENT, agreement, agrees

mujoco_warp = pytest.importorskip("mujoco_warp")

DURATION = 1.0  # s: short episodes, the CPU device steps a few thousand worlds-steps per second
SHORT = 0.3  # s: where only the engine's bookkeeping is tested


def engines(**kwargs):
    cpu = sim.BatchSimulator(duration=kwargs.pop("duration", DURATION), nthread=1, **kwargs)
    warp = sim.BatchSimulator(duration=cpu.duration, engine="warp", device="cpu", worlds=8, **kwargs)
    return cpu, warp


@pytest.fixture(scope="module")
def params():
    return np.random.default_rng(7).random((8, 36))


@pytest.mark.parametrize("kwargs", [{}, {"damage": "C4:2", "reality_gap": "3:1"}], ids=["intact", "C4-real"])
def test_warp_engine_gives_the_cpu_engines_episodes(params, kwargs):
    """Float32 against float64 physics: on short episodes the two engines match to well under a millimetre,
    with the same duty factors and validity (the reality gap's servos, friction and bus delays included)."""
    cpu, warp = engines(**kwargs)
    a, b = cpu.evaluate(params), warp.evaluate(params)
    assert np.abs(a.displacement - b.displacement).max() < 1e-3
    assert np.abs(a.duty_factor - b.duty_factor).max() <= 0.02
    np.testing.assert_array_equal(a.valid, b.valid)
    assert np.abs(a.orientation - b.orientation).max() <= 0.05
    figures = agreement(a, b)
    assert agrees(figures), figures


def test_chunks_and_padding_change_nothing(params):
    """A batch larger than the worlds runs in padded chunks; every episode is computed alone."""
    _, warp8 = engines(duration=SHORT)
    small = sim.BatchSimulator(duration=SHORT, engine="warp", device="cpu", worlds=3)
    a, b = warp8.evaluate(params[:5]), small.evaluate(params[:5])
    np.testing.assert_array_equal(a.forward, b.forward)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(warp8.evaluate(params[:5]).forward, a.forward)  # the same run twice


def test_overflowing_chunks_are_rerun_with_more_room(params, monkeypatch):
    """A chunk whose worlds report a contact or constraint overflow (MuJoCo Warp drops what does not fit)
    is rerun with twice the room, and its episodes are those of ample room; one that keeps overflowing is
    an error, not a silently wrong map."""
    from sim import warp_engine

    _, warp = engines(duration=SHORT)
    expected = warp.evaluate(params[:4])
    engine = warp.warp
    run_chunk = warp_engine.WarpEngine._run_chunk
    reports = iter([engine._room_overflows, 0])

    def overflow_once(self, commands, held):
        flags = run_chunk(self, commands, held)
        flags[0] |= next(reports, 0)
        return flags

    monkeypatch.setattr(warp_engine.WarpEngine, "_run_chunk", overflow_once)
    got = warp.evaluate(params[:4])
    assert engine._room == 2
    assert engine._data.njmax == engine._limits()["njmax"]  # the worlds were allocated again, with the room
    np.testing.assert_array_equal(got.forward, expected.forward)

    monkeypatch.setattr(warp_engine.WarpEngine, "_run_chunk",
                        lambda self, commands, held: np.full(self.worlds, self._room_overflows))
    monkeypatch.setattr(warp_engine, "_MAX_GROWTH", 1)
    with pytest.raises(RuntimeError, match="overflowed"):
        warp.evaluate(params[:4])


def test_engine_errors_say_what_to_do(monkeypatch):
    from hal.errors import AdaptError
    from sim import warp_engine

    with pytest.raises(ValueError, match="engine must be one of cpu, warp"):
        sim.BatchSimulator(engine="gpu")
    with pytest.raises(ValueError, match="warp engine's"):
        sim.BatchSimulator(device="cuda")
    with pytest.raises(AdaptError, match="must be cuda, cuda:N or cpu"):
        _ = sim.BatchSimulator(engine="warp", device="tpu").warp
    if not warp_engine.default_device().startswith("cuda"):
        with pytest.raises(warp_engine.EngineUnavailable, match="Warp sees no GPU"):
            _ = sim.BatchSimulator(engine="warp", device="cuda").warp
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)
    with pytest.raises(ImportError, match="mujoco_warp is not installed") as missing:
        _ = sim.BatchSimulator(engine="warp").warp
    assert missing.value.one_line().endswith("(pip install -e '.[gpu]')")


def test_map_records_its_engine_and_resumes_only_on_it(tmp_path, monkeypatch, capsys):
    """``adapt map new --engine warp`` writes the same map file, with the engine in its metadata, that
    ``map info``, ``map plot`` and ``recover`` read; resuming it on the cpu engine is refused."""
    from tools import cmd_map, scenarios
    from tools.cli import main

    def short(name, **engine):
        task = scenarios.map_task(name, **engine)
        task.simulator.duration = SHORT
        return task

    monkeypatch.setattr(cmd_map, "build_task", short)
    out = tmp_path / "m.npz"
    argv = ["map", "new", "--task", "hexapod-duty", "--evals", "8", "--batch", "4", "--out", str(out),
            "--no-progress"]
    assert main(argv + ["--engine", "warp", "--device", "cpu", "--worlds", "4"]) == 0
    from learning import mapfile

    saved = mapfile.load(out)
    assert saved.metadata["engine"] == {"engine": "warp", "device": "cpu", "worlds": 4,
                                        "mujoco": mujoco.__version__, "mujoco_warp": mujoco_warp.__version__}
    assert saved.evaluations == 8
    assert main(["map", "info", str(out)]) == 0
    assert main(["map", "plot", str(out), "--out", str(tmp_path / "m.png")]) == 0
    assert main(["recover", "--map", str(out), "--damage", "C4", "--leg", "1", "--max-trials", "2",
                 "--no-reality-gap"]) == 0
    capsys.readouterr()
    assert main(argv[:4] + ["--evals", "12", "--out", str(out), "--resume", "--no-progress"]) != 0
    refusal = capsys.readouterr().err.strip().splitlines()
    assert len(refusal) == 1 and "engine" in refusal[0] and "--engine warp" in refusal[0]


@pytest.mark.slow
@pytest.mark.parametrize("damage", [None, "C4:2"], ids=["intact", "C4"])
def test_agreement_on_256_random_gaits(damage):
    """The promise of ``sim.bench.AGREEMENT`` on 5-s episodes (about 2 minutes per condition here)."""
    rng = np.random.default_rng(0)
    p = rng.random((256, 36))
    cpu, warp = engines(duration=5.0, damage=damage)
    warp.worlds = 256
    figures = agreement(cpu.evaluate(p), warp.evaluate(p))
    assert agrees(figures), (figures, AGREEMENT)
