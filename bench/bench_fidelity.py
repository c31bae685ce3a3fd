"""Fidelity of the physics settings against the finest one, and what each costs: the study that chooses
``sim.FAST`` (learning) and ``sim.REFERENCE`` (the real robot's stand-in).

For every setting (time step, integrator, Newton iteration cap and tolerance, the floor contacts' time
constant, the foot's radius): the tripod's 5-s walk; over random 36-parameter gaits, the rank correlation
of the forward displacement with the finest setting's, the error of the final position, of the 3-s
endpoint and of the duty factors, and how often both agree on validity; the tick sensitivity, how far a
5-s walk changes when every servo goal moves by one encoder tick, against the finest setting's own; the
mean Newton iterations per step; and the cost of an episode on one core, timed together for all settings
at the end, after waiting for the machine to be quiet. Results go to a JSON checkpoint after every
setting, so an interrupted run resumes; the report is generated from the JSON alone::

    MUJOCO_GL=egl nice .venv/bin/python bench/bench_fidelity.py [--sim-bench-before DIR]
    .venv/bin/python bench/bench_fidelity.py --from-json

``--sim-bench-before DIR`` also runs ``adapt sim bench`` on one core in DIR (an export of an earlier tree)
and here, interleaved, to compare the learning simulator's throughput before and after a change of FAST.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.stats import spearmanr

import sim
from controllers import TRIPOD_PARAMS
from sim import hexapod
from sim.damage import Damage
from sim.physics import MUJOCO_TIMECONST, PhysicsSettings
from sim.servo import TICK

ROOT = Path(__file__).resolve().parents[1]
JSON_PATH = ROOT / "docs" / "simulation.json"
DOC_PATH = ROOT / "docs" / "simulation.md"
COMMAND = "MUJOCO_GL=egl nice .venv/bin/python bench/bench_fidelity.py"
MIN_RHO = 0.97  # FAST must rank random gaits at least this much like the finest setting
MAX_TICK_RATIO = 2.0  # and react to a one-tick change of the goals within this factor of it
COST_TIE = 1.1  # candidates within 10% of the cheapest one's cost are equals: the timing's noise
REF_BUDGET = 3.0  # REFERENCE: a real robot's episode may cost this many learning episodes
FIGURES = ("rho", "end_error_mean", "duty_error", "tick_median", "tick_p90")  # equal figures: the same physics


class Feet(Damage):
    """Every foot sphere at another radius, the leg still reaching as far: a model edit for the study
    (``Damage.edit_spec`` is the hook that runs before the contacts are added), not a damage."""

    def __init__(self, radius: float):
        self.radius = radius

    @property
    def name(self) -> str:
        return f"feet-{100 * self.radius:g}cm"

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        for leg in hexapod.present_legs(spec):
            hexapod.shape_tibia(spec, leg, foot_radius=self.radius)


@dataclasses.dataclass(frozen=True)
class FloorPairsOnly(PhysicsSettings):
    """The settings on a model whose legs collide with the floor only: what the leg-leg and leg-body pairs
    cost (a model without them would miss the legs touching that invalidates a gait, spec 3.1)."""

    def apply(self, spec: mujoco.MjSpec) -> None:
        super().apply(spec)
        for pair in list(spec.pairs):
            if hexapod.FLOOR not in (pair.geomname1, pair.geomname2):
                spec.delete(pair)


@dataclasses.dataclass(frozen=True)
class Setting:
    group: str
    physics: PhysicsSettings
    foot_radius: float = hexapod.FOOT_RADIUS

    @property
    def key(self) -> str:
        return describe(self.physics, self.foot_radius, self.leg_pairs)

    @property
    def leg_pairs(self) -> bool:
        return not isinstance(self.physics, FloorPairsOnly)

    def simulator(self, nthread: int, chunk: int = 64) -> sim.BatchSimulator:
        damage = None if self.foot_radius == hexapod.FOOT_RADIUS else Feet(self.foot_radius)
        return sim.BatchSimulator(physics=self.physics, damage=damage, nthread=nthread, chunk=chunk)


def describe(physics: PhysicsSettings, foot_radius: float = hexapod.FOOT_RADIUS, leg_pairs: bool = True) -> str:
    """A setting's name: the time step, integrator and solver, then what differs from the model's defaults."""
    text = f"{1000 * physics.timestep:g} ms {physics.integrator} it {physics.iterations}/{physics.ls_iterations}"
    default = PhysicsSettings()
    if physics.tolerance != default.tolerance:
        text += f" tol {physics.tolerance:g}"
    if physics.contact_timeconst != MUJOCO_TIMECONST:
        text += f" contact {1000 * physics.contact_timeconst:g} ms"
    if foot_radius != hexapod.FOOT_RADIUS:
        text += f" foot {100 * foot_radius:g} cm"
    if not leg_pairs:
        text += " floor pairs only"
    return text


def converged(timestep: float, integrator: str = "implicitfast", **changes: float) -> PhysicsSettings:
    """A solver that runs until MuJoCo's tolerance (its iteration count stays far below the cap)."""
    return PhysicsSettings(timestep=timestep, integrator=integrator, iterations=100, ls_iterations=50, **changes)


def capped(timestep: float, integrator: str, iterations: int) -> PhysicsSettings:
    """A Newton solver stopped after ``iterations`` iterations (and as many line-search steps, 5 to 50)."""
    return PhysicsSettings(timestep=timestep, integrator=integrator, iterations=iterations,
                           ls_iterations=max(5, min(iterations, 50)))


FINEST = Setting("time step", converged(0.0005))


def settings() -> list[Setting]:
    """The finest first (everything is compared with it), then the rest. Time steps divide the 30-ms tick."""
    out = [FINEST]
    out += [Setting("time step", converged(dt)) for dt in (0.001, 0.0015, 0.002, 0.0025, 0.003, 0.005, 0.010)]
    out += [Setting("time step", converged(dt, "euler")) for dt in (0.001, 0.002, 0.005, 0.010)]
    out += [Setting("time step", converged(dt, "rk4")) for dt in (0.005, 0.010)]
    for dt in (0.002, 0.005, 0.010):
        for integrator in ("euler", "implicitfast"):
            out += [Setting("solver", capped(dt, integrator, it)) for it in (3, 10)]
    out += [Setting("solver", capped(dt, "euler", 10)) for dt in (0.001, 0.0015, 0.0025, 0.003)]
    out.append(Setting("solver", capped(0.010, "euler", 50)))
    for dt in (0.005, 0.010):
        out += [Setting("solver", converged(dt, "euler", tolerance=tol)) for tol in (1e-4, 1e-6)]
    out.append(Setting("solver", converged(0.002, tolerance=1e-10)))
    for dt in (0.001, 0.002, 0.005, 0.010):
        for k in (2, 4, 10):
            timeconst = round(k * dt, 6)
            if timeconst != MUJOCO_TIMECONST:
                out.append(Setting("floor contact", converged(dt, contact_timeconst=timeconst)))
    out += [Setting("foot", converged(0.002), foot_radius=r) for r in (0.008, 0.016)]
    out += [Setting("contact pairs", FloorPairsOnly(**dataclasses.asdict(capped(dt, "euler", 10))))
            for dt in (0.001, 0.002, 0.005, 0.010)]
    return out


# --- measuring -------------------------------------------------------------------------------------


def measure(setting: Setting, params: np.ndarray, tick_gaits: int, threads: int) -> dict:
    """Raw results of one setting: the gaits, the same gaits' first ``tick_gaits`` a tick off, the tripod."""
    simulator = setting.simulator(threads)
    try:
        gaits = simulator.evaluate(params)
        tripod = simulator.evaluate(TRIPOD_PARAMS[None])
        shifted = simulator.targets(params[:tick_gaits]) + TICK
        ticked = simulator.describe(*simulator.rollout(simulator.controls_for(shifted)))
        iterations = newton_iterations(simulator)
    finally:
        simulator.close()
    return {
        "forward": gaits.forward, "displacement": gaits.displacement, "endpoint": gaits.endpoint,
        "duty_factor": gaits.duty_factor, "valid": gaits.valid, "tick_forward": ticked.forward,
        "tripod": {"forward": float(tripod.forward[0]), "lateral": float(tripod.displacement[0, 1]),
                   "yaw": float(tripod.yaw[0]), "duty_factor": tripod.duty_factor[0].tolist(),
                   "valid": bool(tripod.valid[0])},
        "newton_iterations": iterations,
    }


def newton_iterations(simulator: sim.BatchSimulator) -> float:
    """Mean Newton iterations per physics step of the tripod's walk."""
    model = simulator.sim.model
    data = sim.model.new_data(simulator.sim)
    counts = []
    for ctrl in simulator.controls(TRIPOD_PARAMS[None])[0]:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        counts.append(int(data.solver_niter[0]))
    return float(np.mean(counts))


def compare(raw: dict, ref: dict) -> dict:
    """The study's figures for one setting against the finest setting's raw results."""
    fwd, ref_fwd = np.asarray(raw["forward"]), np.asarray(ref["forward"])
    end = np.linalg.norm(np.asarray(raw["displacement"]) - np.asarray(ref["displacement"]), axis=1)
    end3 = np.linalg.norm(np.asarray(raw["endpoint"]) - np.asarray(ref["endpoint"]), axis=1)
    tick = np.abs(np.asarray(raw["tick_forward"]) - fwd[:len(raw["tick_forward"])])
    ref_tick = tick_change(ref)
    finite = np.isfinite(fwd).all() and np.isfinite(raw["tick_forward"]).all()
    median_95, p90_95 = tick_ratio_interval(tick, ref_tick)
    return {
        "rho": float(spearmanr(fwd, ref_fwd)[0]) if finite else float("nan"),
        "end_error_mean": float(end.mean()), "end_error_median": float(np.median(end)),
        "endpoint3_error_mean": float(end3.mean()),
        "duty_error": float(np.abs(np.asarray(raw["duty_factor"]) - np.asarray(ref["duty_factor"])).mean()),
        "valid_agreement": float(np.mean(np.asarray(raw["valid"]) == np.asarray(ref["valid"]))),
        "valid_share": float(np.mean(raw["valid"])),
        "finite": bool(finite),
        "tick_median": float(np.median(tick)), "tick_p90": float(np.percentile(tick, 90)),
        "tick_ratio_median": float(np.median(tick) / np.median(ref_tick)),
        "tick_ratio_p90": float(np.percentile(tick, 90) / np.percentile(ref_tick, 90)),
        "tick_ratio_median_95": median_95, "tick_ratio_p90_95": p90_95,
    }


def tick_ratio_interval(tick: np.ndarray, ref_tick: np.ndarray, draws: int = 2000) -> tuple[list, list]:
    """95% intervals of the median's and the 90th percentile's ratios to the finest setting's, from paired
    bootstrap resamples of the gaits (both settings ran the same gaits)."""
    rows = np.random.default_rng(0).integers(0, len(tick), (draws, len(tick)))
    a, b = tick[rows], ref_tick[rows]
    out = []
    for q in (50, 90):
        ratio = np.percentile(a, q, axis=1) / np.percentile(b, q, axis=1)
        out.append(np.percentile(ratio, [2.5, 97.5]).tolist())
    return out[0], out[1]


def tick_change(raw: dict) -> np.ndarray:
    return np.abs(np.asarray(raw["tick_forward"]) - np.asarray(raw["forward"])[:len(raw["tick_forward"])])


def wait_for_quiet(max_load: float, max_wait: float) -> list[float]:
    """Wait (up to ``max_wait`` s) until the 1-minute load average is below ``max_load``; the loads seen."""
    seen = [os.getloadavg()[0]]
    deadline = time.monotonic() + max_wait
    while seen[-1] >= max_load and time.monotonic() < deadline:
        time.sleep(15)
        seen.append(os.getloadavg()[0])
    return seen


def time_settings(chosen: list[Setting], params: np.ndarray, repeats: int) -> dict:
    """Milliseconds per 5-s episode on one core (the end-to-end ``evaluate`` in this thread), all settings
    interleaved so a change of load hits them alike; the median of the repeats. The cost is the process's CPU
    time, which other work on a shared machine inflates far less than the wall clock (also recorded)."""
    sims = {s.key: s.simulator(1) for s in chosen}
    counts = {}
    for s in chosen:
        sims[s.key].evaluate(params[:1])
        steps = sims[s.key].n_steps * (4 if s.physics.integrator == "rk4" else 1)
        counts[s.key] = int(np.clip(8000 // steps, 2, 16))  # about a third of a second per measurement
    cpu: dict[str, list[float]] = {key: [] for key in sims}
    wall: dict[str, list[float]] = {key: [] for key in sims}
    for _ in range(repeats):
        for key, simulator in sims.items():
            c, t = time.process_time(), time.perf_counter()
            simulator.evaluate(params[:counts[key]])
            cpu[key].append(1000 * (time.process_time() - c) / counts[key])
            wall[key].append(1000 * (time.perf_counter() - t) / counts[key])
    for simulator in sims.values():
        simulator.close()
    return {key: {"ms_per_episode": statistics.median(v), "wall_ms_per_episode": statistics.median(wall[key]),
                  "episodes": counts[key], "repeats": repeats, "spread": (max(v) - min(v)) / statistics.median(v)}
            for key, v in cpu.items()}


def sim_bench(before: Path, rounds: int) -> dict:
    """``adapt sim bench --threads 1`` in the tree ``before`` and in this one, interleaved."""
    code = "import sys; from tools.cli import main; sys.exit(main())"
    args = ["sim", "bench", "--json", "--threads", "1", "--episodes", "64", "--repeats", "3"]
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    for _ in range(rounds):
        for name, tree in (("before", before.resolve()), ("after", ROOT)):
            env = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
            out = subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env=env, check=True,
                                 capture_output=True, text=True).stdout
            runs[name].append(json.loads(out))
    return {name: {"episodes_per_s": statistics.median(r["episodes_per_s"] for r in v),
                   "timestep_s": v[0]["timestep_s"],
                   "us_per_step_per_core": statistics.median(r["us_per_step_per_core"] for r in v),
                   "rounds": len(v)} for name, v in runs.items()}


def rounded(value: object) -> object:
    """JSON-ready values: arrays as lists, floats to 6 significant digits."""
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return rounded(value.tolist())
    if isinstance(value, list | tuple):
        return [rounded(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(f"{float(value):.6g}")
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def save(doc: dict, path: Path) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rounded(doc), indent=1) + "\n")
    tmp.replace(path)


def run(args: argparse.Namespace) -> dict:
    path = Path(args.json)
    doc = json.loads(path.read_text()) if path.exists() else {}
    meta = {"gaits": args.gaits, "tick_gaits": args.tick_gaits, "seed": args.seed}
    if doc.get("meta", {}).get("study") != meta:
        doc = {"meta": {"study": meta}, "settings": {}}
    doc["meta"].setdefault("fast_when_run", dataclasses.asdict(sim.FAST))
    doc["meta"].setdefault("reference_when_run", dataclasses.asdict(sim.REFERENCE))
    doc["meta"].update(mujoco=mujoco.__version__, cpus=os.cpu_count(), machine=platform.processor() or platform.machine(),
                       tick_rad=TICK, finest=FINEST.key)
    params = np.random.default_rng(args.seed).random((args.gaits, len(TRIPOD_PARAMS)))
    chosen = settings()
    for setting in chosen:
        if setting.key in doc["settings"]:
            continue
        t = time.perf_counter()
        raw = measure(setting, params, args.tick_gaits, args.threads)
        if setting is FINEST:
            doc["finest_raw"] = {k: v for k, v in raw.items() if k not in ("tripod", "newton_iterations")}
        entry = {"group": setting.group, "physics": dataclasses.asdict(setting.physics),
                 "foot_radius": setting.foot_radius, "leg_pairs": setting.leg_pairs, "tripod": raw["tripod"],
                 "newton_iterations": raw["newton_iterations"], **compare(raw, doc["finest_raw"])}
        doc["settings"][setting.key] = entry
        save(doc, path)
        print(f"{setting.key:45s} rho {entry['rho']:.3f}  tick x{entry['tick_ratio_median']:.2f}  "
              f"({time.perf_counter() - t:.0f} s)", flush=True)
    if args.retime or "timing" not in doc:
        loads = wait_for_quiet(args.quiet_load, args.quiet_wait)
        timing = time_settings(chosen, params, args.repeats)
        doc["timing"] = {"settings": timing, "load_before": loads[-1], "waited_s": 15 * (len(loads) - 1),
                         "load_after": os.getloadavg()[0], "quiet_load": args.quiet_load,
                         "when": time.strftime("%Y-%m-%d %H:%M")}
        save(doc, path)
    if args.sim_bench_before:
        loads = wait_for_quiet(args.quiet_load, args.quiet_wait)
        doc["sim_bench"] = {**sim_bench(Path(args.sim_bench_before), args.rounds), "load_before": loads[-1],
                            "load_after": os.getloadavg()[0], "when": time.strftime("%Y-%m-%d %H:%M")}
        save(doc, path)
    return doc


# --- the report ------------------------------------------------------------------------------------


def cost(doc: dict, key: str) -> float:
    return doc["timing"]["settings"][key]["ms_per_episode"]


def same_model(entry: dict) -> bool:
    """Whether the setting runs the robot's model (not another foot or fewer contact pairs)."""
    return entry["foot_radius"] == hexapod.FOOT_RADIUS and entry["leg_pairs"]


def fast_failures(entry: dict) -> list[str]:
    """Why a setting cannot be the learning simulator's (empty: it can)."""
    out = []
    if not same_model(entry):
        out.append("another model")
    if not entry["finite"] or not entry["rho"] >= MIN_RHO:
        out.append(f"rho {entry['rho']:.3f} < {MIN_RHO}")
    for k, name in (("median", "median"), ("p90", "90th percentile")):
        ratio = entry[f"tick_ratio_{k}"]
        if not 1 / MAX_TICK_RATIO <= ratio <= MAX_TICK_RATIO:
            out.append(f"tick sensitivity x{ratio:.2f} ({name})")
    return out


def infidelity(entry: dict) -> float:
    """How far the setting's tick sensitivity is from the finest's, both statistics, on a log scale."""
    return abs(math.log(entry["tick_ratio_median"])) + abs(math.log(entry["tick_ratio_p90"]))


def choose_fast(doc: dict) -> tuple[str, list[str]]:
    """The cheapest candidate, and the others within ``COST_TIE`` of its cost (the timing's noise). Among
    those, the closest to the finest setting; among equal figures (the same physics), the lowest solver caps
    (the least work in the worst case), then Euler (the simpler integrator)."""
    s = doc["settings"]
    candidates = [k for k, e in s.items() if not fast_failures(e)]
    cheapest = min(cost(doc, k) for k in candidates)
    ties = [k for k in candidates if cost(doc, k) <= COST_TIE * cheapest]
    fast = min(ties, key=lambda k: (round(infidelity(s[k]), 3), s[k]["physics"]["iterations"],
                                    s[k]["physics"]["ls_iterations"], s[k]["physics"]["integrator"] != "euler"))
    return fast, [k for k in ties if k != fast]


def choose_reference(doc: dict, fast: str) -> str:
    """The finest time step (implicitfast, converged, the robot's model) that costs at most ``REF_BUDGET``
    learning episodes."""
    s = doc["settings"]
    steps = [k for k, e in s.items() if e["group"] == "time step" and e["physics"]["integrator"] == "implicitfast"
             and e["physics"]["iterations"] == 100 and same_model(e)]
    affordable = [k for k in steps if cost(doc, k) <= REF_BUDGET * cost(doc, fast)]
    return min(affordable, key=lambda k: s[k]["physics"]["timestep"])


def core_hours(ms: float) -> float:
    """Core-hours per million episodes."""
    return ms * 1e6 / 1000 / 3600


def report(doc: dict) -> str:
    s, meta = doc["settings"], doc["meta"]
    study, finest, timing = meta["study"], meta["finest"], doc["timing"]
    fast, ties = choose_fast(doc)
    ref = choose_reference(doc, fast)
    ms = {k: cost(doc, k) for k in s}
    ref_tick = tick_change(doc["finest_raw"])
    repeats = next(iter(timing["settings"].values()))["repeats"]
    lines = [
        "# Simulation fidelity: which physics settings learn, and which stand in for the robot",
        "",
        "Generated by `bench/bench_fidelity.py` from `docs/simulation.json`. The run resumes from the JSON (delete "
        "it, or some settings' entries, to measure them again; `--retime` times all settings again); the second "
        "command rewrites this page only:",
        "",
        "    " + COMMAND + " [--sim-bench-before DIR]",
        "    .venv/bin/python bench/bench_fidelity.py --from-json",
        "",
        f"MuJoCo {meta['mujoco']}, {meta['cpus']} cores. Every setting is compared with the finest, **{finest}** "
        "(implicitfast, a Newton solver run to MuJoCo's tolerance, MuJoCo's 20-ms contact time constant, the "
        f"model's {100 * hexapod.FOOT_RADIUS:g}-cm feet), on {study['gaits']} random 36-parameter gaits (seed "
        f"{study['seed']}) and the tripod: 5-s episodes on the HAL's 30-ms tick schedule.",
        "",
        "## What is measured",
        "",
        "- **rho**: Spearman rank correlation of the forward displacement with the finest setting's: does the "
        "setting order gaits as the finest does (what a map and its elites depend on).",
        "- **end error**: distance between the final (5-s) positions, mean / median over the gaits (the 3-s "
        "endpoints of spec 3.3 are in the JSON); **duty err**: mean absolute duty-factor error (spec 3.1) over "
        "gaits and legs; **valid**: the share of gaits on which both agree on validity.",
        f"- **tick**: |forward(goals + 1 tick) - forward(goals)| over {study['tick_gaits']} gaits, every servo "
        f"goal moved by one MX-28 encoder tick (2 pi / 4096 rad) for the whole walk: median / 90th percentile in "
        f"mm, and their ratios to the finest setting's own ({1000 * np.median(ref_tick):.2f} mm median, "
        f"{1000 * np.percentile(ref_tick, 90):.2f} mm 90th percentile). A setting much more sensitive than the "
        "finest invents chaos that a learner would fit and a robot would not reproduce; one much less sensitive "
        "hides the real one.",
        "- **tripod**: the reference tripod's 5-s forward displacement and mean duty factor; **Newton**: mean "
        "solver iterations per physics step on the tripod's walk.",
        f"- **ms/ep**: milliseconds of CPU time per 5-s episode on one core (`BatchSimulator.evaluate`, one "
        f"thread: CPU time, because a busy machine inflates it far less than the wall clock, which the JSON also "
        f"holds), all settings timed together, interleaved, median of {repeats} repeats, {timing['when']}. The machine is "
        f"shared: the 1-minute load average was {timing['load_before']:.2f} before (after waiting "
        f"{timing['waited_s']:.0f} s for it to drop below {timing['quiet_load']:g}) and {timing['load_after']:.2f} "
        f"after, on {meta['cpus']} cores; compare costs within this table only.",
        "",
        "## Results",
        "",
        "| setting | ms/ep | rho | end error (cm) mean / median | duty err | valid | tick (mm) median / p90 "
        "| tick ratio median / p90 | tripod (m) | tripod duty | Newton |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for group in dict.fromkeys(e["group"] for e in s.values()):
        lines.append(f"| *{group}* | | | | | | | | | | |")
        for key in sorted((k for k, e in s.items() if e["group"] == group), key=lambda k: ms[k]):
            e = s[key]
            mark = " **FAST**" if key == fast else " **REFERENCE**" if key == ref else ""
            mark += " *finest*" if key == finest else ""
            ok = "" if fast_failures(e) else " ✓"
            lines.append(
                f"| {key}{mark}{ok} | {ms[key]:.1f} | {e['rho']:.3f} | {100 * e['end_error_mean']:.1f} / "
                f"{100 * e['end_error_median']:.1f} | {e['duty_error']:.3f} | {e['valid_agreement']:.2f} | "
                f"{1000 * e['tick_median']:.2f} / {1000 * e['tick_p90']:.2f} | "
                f"x{e['tick_ratio_median']:.2f} / x{e['tick_ratio_p90']:.2f} | "
                f"{e['tripod']['forward']:.3f} | {np.mean(e['tripod']['duty_factor']):.3f} | "
                f"{e['newton_iterations']:.2f} |")
    lines += ["", "✓: meets the learning simulator's criteria (below). \"it A/B\": at most A Newton iterations and B "
              "line-search iterations; \"tol\": the solver's tolerance where it is not MuJoCo's 1e-8; \"contact\": "
              "the floor contacts' time constant where it is not MuJoCo's 20 ms; \"floor pairs only\": the model "
              "without its leg-leg and leg-body contact pairs.", ""]
    lines += choice_section(doc, fast, ties, ref)
    lines += findings(doc, fast)
    lines += bench_section(doc)
    return "\n".join(lines) + "\n"


def interval(entry: dict, k: str) -> str:
    low, high = entry[f"tick_ratio_{k}_95"]
    name = {"median": "median", "p90": "90th percentile"}[k]
    return f"x{entry[f'tick_ratio_{k}']:.2f} ({name}; 95% interval {low:.2f}-{high:.2f})"


def choice_section(doc: dict, fast: str, ties: list[str], ref: str) -> list[str]:
    s, meta = doc["settings"], doc["meta"]
    ms = {k: cost(doc, k) for k in s}
    e, r = s[fast], s[ref]
    old = describe(PhysicsSettings(**meta["fast_when_run"]))
    old_ref = describe(PhysicsSettings(**meta["reference_when_run"]))
    lines = [
        "## The choice",
        "",
        f"**FAST = {fast}**, {ms[fast]:.1f} ms per episode: the cheapest setting that ranks random gaits with rho >= "
        f"{MIN_RHO} and whose tick sensitivity, median and 90th percentile, stays within {MAX_TICK_RATIO:g}x of "
        f"the finest setting's: rho {e['rho']:.3f}, final positions {100 * e['end_error_median']:.1f} cm apart "
        f"(median), duty factors {e['duty_error']:.3f} apart, validity agreeing on "
        f"{100 * e['valid_agreement']:.0f}% of the gaits, tick sensitivity {interval(e, 'median')} and "
        f"{interval(e, 'p90')}; the tripod walks {e['tripod']['forward']:.3f} m against the "
        f"finest's {s[meta['finest']]['tripod']['forward']:.3f} m.",
    ]
    if ties:
        lines[-1] += (f" Within {100 * (COST_TIE - 1):.0f}% of its cost (the timing's noise) also "
                      + ", ".join(f"{k} ({ms[k]:.1f} ms)" for k in ties)
                      + "; of those, FAST is the closest to the finest setting's tick sensitivity, and among "
                        "equal figures the one with the lowest solver caps, then Euler.")
    cheaper = [k for k in s if ms[k] < ms[fast] and same_model(s[k]) and fast_failures(s[k])]
    if cheaper:
        lines += ["", "Every cheaper setting misses a criterion (by time step, the one of its settings that misses "
                  "the fewest, closest to the finest):", ""]
        for dt in sorted({s[k]["physics"]["timestep"] for k in cheaper}, reverse=True):
            at = [k for k in cheaper if s[k]["physics"]["timestep"] == dt]
            best = min(at, key=lambda k: (len(fast_failures(s[k])), infidelity(s[k])))
            lines.append(f"- {1000 * dt:g} ms, {len(at)} settings from {min(ms[k] for k in at):.1f} ms: {best}, "
                         + ", ".join(fast_failures(s[best])))
    lines.append("")
    if old in ms:
        ratio = ms[fast] / ms[old]
        o = s[old]
        lines.append(f"FAST when the study ran was {old}: {ms[old]:.1f} ms per episode, rho {o['rho']:.3f}, tick "
                     f"sensitivity {interval(o, 'median')} and {interval(o, 'p90')}. The new FAST costs {ratio:.2f}x "
                     f"as much per episode: a million 5-s episodes take {core_hours(ms[fast]):.1f} core-hours "
                     f"instead of {core_hours(ms[old]):.1f}.")
        lines.append("")
        if ratio > 1.5:
            lines += buy_back(doc, fast, old)
    lines.append(
        f"**REFERENCE = {ref}**, the real robot's physics (the reality gap's, `sim.reality_gap`): the finest time "
        f"step whose episodes cost at most {REF_BUDGET:g} learning episodes ({ms[ref]:.1f} ms, "
        f"{ms[ref] / ms[fast]:.1f}x FAST), so that the robot's trials on the HAL path and the reality gap's batches "
        f"of them stay affordable: rho {r['rho']:.3f}, final positions {100 * r['end_error_median']:.1f} cm apart "
        f"(median), tick sensitivity {interval(r, 'median')} and {interval(r, 'p90')}. Finer steps cost "
        + ", ".join(f"{ms[k]:.1f} ms ({k})" for k in sorted(s, key=lambda k: ms[k])
                    if s[k]["group"] == "time step" and s[k]["physics"]["timestep"] < r["physics"]["timestep"]
                    and s[k]["physics"]["integrator"] == "implicitfast")
        + ".")
    if old_ref != ref and old_ref in s:
        lines[-1] += (f" REFERENCE when the study ran was {old_ref}: rho {s[old_ref]['rho']:.3f}, tick "
                      f"sensitivity x{s[old_ref]['tick_ratio_median']:.2f} / x{s[old_ref]['tick_ratio_p90']:.2f}.")
    code_fast, code_ref = describe(sim.FAST), describe(sim.REFERENCE)
    lines += ["", "`sim/physics.py` holds these two settings." if (code_fast, code_ref) == (fast, ref) else
              f"`sim/physics.py` holds FAST = {code_fast} and REFERENCE = {code_ref}, not the study's choice.", ""]
    return lines


def buy_back(doc: dict, fast: str, old: str) -> list[str]:
    """What the study offers to recover the cost of a dearer FAST, at FAST's time step."""
    s = doc["settings"]
    ms = {k: cost(doc, k) for k in s}
    e = s[fast]
    dt = e["physics"]["timestep"]
    base = describe(capped(dt, "euler", 10))
    lines = ["What could buy it back:", ""]
    best = ms[fast]

    def verdict(key: str) -> str:
        return "meets the criteria" if not fast_failures(s[key]) else "misses: " + ", ".join(fast_failures(s[key]))

    pairs = describe(FloorPairsOnly(**dataclasses.asdict(capped(dt, "euler", 10))), leg_pairs=False)
    if pairs in s and base in s:
        saving = 1 - ms[pairs] / ms[base]
        best *= 1 - max(saving, 0)
        same = all(s[pairs][f] == s[base][f] for f in FIGURES)
        lines.append(f"- Fewer contact pairs: without the leg-leg and leg-body pairs ({pairs}) an episode costs "
                     f"{100 * saving:.0f}% less" + (", with the same figures on these gaits" if same else "")
                     + ", but legs would pass through each other and the validity rule (spec 3.1) would no longer "
                     "see them touch.")
    low = describe(capped(dt, e["physics"]["integrator"], 3))
    if low in s:
        lines.append(f"- Solver iterations: Newton needs {e['newton_iterations']:.2f} iterations per step on "
                     f"average, so a cap of 3 ({low}, {ms[low]:.1f} ms, {verdict(low)}) saves "
                     f"{100 * (1 - ms[low] / ms[fast]):.0f}%, and caps of 10 and more never bind.")
        if not fast_failures(s[low]):
            best *= min(1.0, ms[low] / ms[fast])
    for k in sorted((k for k in s if s[k]["physics"]["integrator"] == "rk4"), key=lambda k: ms[k]):
        lines.append(f"- A higher-order integrator: {k}, {ms[k]:.1f} ms, {verdict(k)}.")
    if best > 1.5 * ms[old]:
        lines += ["", f"Together they would leave {best / ms[old]:.1f}x the old FAST's cost, and the pairs belong to "
                  "the model: the difference is the price of the time step the tick criterion needs. "
                  "`adapt sim bench` before and after is below."]
    lines.append("")
    return lines


def findings(doc: dict, fast: str) -> list[str]:
    s = doc["settings"]
    ms = {k: cost(doc, k) for k in s}
    finest = doc["meta"]["finest"]
    base = {(e["physics"]["timestep"], e["physics"]["integrator"]): k for k, e in s.items() if e["group"] == "time step"}
    dts = sorted({t for t, i in base if i == "implicitfast"}, reverse=True)
    lines = ["## What else the numbers say", ""]
    lines.append("- Time step (implicitfast, converged): rho " + ", ".join(
        f"{1000 * t:g} ms {s[base[(t, 'implicitfast')]]['rho']:.3f}" for t in dts)
        + "; tick sensitivity (median) " + ", ".join(
        f"x{s[base[(t, 'implicitfast')]]['tick_ratio_median']:.2f}" for t in dts)
        + "; the tripod " + ", ".join(f"{s[base[(t, 'implicitfast')]]['tripod']['forward']:.3f}" for t in dts)
        + " m.")
    pairs = [(t, base[(t, "euler")], base[(t, "implicitfast")]) for t in dts if (t, "euler") in base]
    same = all(all(s[a][f] == s[b][f] for f in FIGURES) for _, a, b in pairs)
    if same:
        lines.append("- Euler and implicitfast give the same figures at every step ("
                     + ", ".join(f"{1000 * t:g} ms" for t, _, _ in pairs) + "): the servos' only velocity-dependent "
                     "force is joint damping (the back-EMF), which MuJoCo's Euler already integrates implicitly, so "
                     "implicitfast has nothing more to integrate. Costs: " + ", ".join(
                         f"{1000 * t:g} ms {ms[a]:.1f} vs {ms[b]:.1f}" for t, a, b in pairs) + " ms.")
    else:
        lines.append("- Euler against implicitfast: " + ", ".join(
            f"{1000 * t:g} ms rho {s[a]['rho']:.3f} vs {s[b]['rho']:.3f}, tick x{s[a]['tick_ratio_median']:.2f} vs "
            f"x{s[b]['tick_ratio_median']:.2f}, {ms[a]:.1f} vs {ms[b]:.1f} ms" for t, a, b in pairs) + ".")
    rk4 = [k for k, e in s.items() if e["physics"]["integrator"] == "rk4"]
    if rk4:
        def quarter(k: str) -> str:
            q = base.get((round(s[k]["physics"]["timestep"] / 4, 7), "implicitfast"))
            return (f"; a four times smaller step ({q}): tick x{s[q]['tick_ratio_median']:.2f} / "
                    f"x{s[q]['tick_ratio_p90']:.2f}, {ms[q]:.1f} ms" if q else "")

        lines.append("- RK4 (four evaluations per step): " + "; ".join(
            f"{k}: rho {s[k]['rho']:.3f}, tick x{s[k]['tick_ratio_median']:.2f} / x{s[k]['tick_ratio_p90']:.2f}, "
            f"{ms[k]:.1f} ms ({ms[k] / ms[base[(s[k]['physics']['timestep'], 'implicitfast')]]:.1f}x implicitfast "
            f"at its step){quarter(k)}" for k in rk4) + ".")
    solver = sorted((k for k, e in s.items() if e["group"] == "solver"),
                    key=lambda k: (-s[k]["physics"]["timestep"], s[k]["physics"]["iterations"]))
    capped_10 = [(k, describe(converged(s[k]["physics"]["timestep"], s[k]["physics"]["integrator"]))) for k in solver
                 if s[k]["physics"]["iterations"] >= 10 and s[k]["physics"]["tolerance"] == PhysicsSettings.tolerance]
    exact = all(s[k][f] == s[c][f] for k, c in capped_10 if c in s for f in FIGURES)
    lines.append("- Solver: converged, Newton needs on average " + ", ".join(
        f"{s[base[(t, 'implicitfast')]]['newton_iterations']:.2f} ({1000 * t:g} ms)" for t in dts)
        + " iterations per step. " + "; ".join(
        f"{k}: rho {s[k]['rho']:.3f}, tick x{s[k]['tick_ratio_median']:.2f} / x{s[k]['tick_ratio_p90']:.2f}"
        for k in solver if s[k]["physics"]["iterations"] < 10 or s[k]["physics"]["tolerance"] != 1e-8)
        + (". Every cap of 10 or more gives the converged solver's figures exactly." if exact else
           ". Caps of 10 or more: " + "; ".join(f"{k}: rho {s[k]['rho']:.3f}, tick x{s[k]['tick_ratio_median']:.2f}"
                                               for k, _ in capped_10) + "."))
    contact = sorted((k for k, e in s.items() if e["group"] == "floor contact"),
                     key=lambda k: (-s[k]["physics"]["timestep"], s[k]["physics"]["contact_timeconst"]))
    if contact:
        lines.append("- Floor contact time constant (implicitfast, converged; the finest keeps MuJoCo's 20 ms): "
                     + "; ".join(f"{k}: rho {s[k]['rho']:.3f}, end error {100 * s[k]['end_error_median']:.1f} cm, "
                                 f"duty err {s[k]['duty_error']:.3f}, tick x{s[k]['tick_ratio_median']:.2f}"
                                 for k in contact)
                     + ".")
        by_step = {}
        for k in contact:
            dt = s[k]["physics"]["timestep"]
            by_step.setdefault(dt, []).append(s[k]["end_error_median"])
        default = {dt: s[base[(dt, "implicitfast")]]["end_error_median"] for dt in by_step}
        if all(min(v) > default[dt] for dt, v in by_step.items()):
            lines[-1] += (" At every step another time constant moves the final positions more than the step does "
                          "with MuJoCo's (median end error, other constants against 20 ms: " + ", ".join(
                              f"{1000 * dt:g} ms {100 * min(v):.1f}-{100 * max(v):.1f} against "
                              f"{100 * default[dt]:.1f} cm" for dt, v in sorted(by_step.items(), reverse=True))
                          + "): it is another floor, not a finer simulation of this one. The model keeps MuJoCo's "
                          "default, and the reality gap varies the floor around it (`sim.reality_gap`).")
    feet = [k for k, e in s.items() if e["group"] == "foot"]
    if feet:
        at = base[(s[feet[0]]["physics"]["timestep"], "implicitfast")]
        matters = any(s[k]["rho"] < MIN_RHO for k in feet)
        lines.append(f"- Foot radius (the model's is {100 * hexapod.FOOT_RADIUS:g} cm): " + "; ".join(
            f"{100 * s[k]['foot_radius']:g} cm: rho {s[k]['rho']:.3f}, tripod {s[k]['tripod']['forward']:.3f} m, "
            f"duty {np.mean(s[k]['tripod']['duty_factor']):.3f}, tick x{s[k]['tick_ratio_median']:.2f}" for k in feet)
            + f"; the model's foot at the same step: rho {s[at]['rho']:.3f}, tripod {s[at]['tripod']['forward']:.3f} m, "
            f"tick x{s[at]['tick_ratio_median']:.2f}. "
            + ("The foot's size changes the ranking: the model's foot should be measured on the robot."
               if matters else "The foot's size does not change the ranking, so the model keeps its foot (no "
               "thinner than the segments, so the tibia never reaches the floor first)."))
    only = [k for k, e in s.items() if not e["leg_pairs"]]
    saved = [(k, describe(capped(s[k]["physics"]["timestep"], "euler", 10))) for k in only]
    lines.append("- Contact pairs: the leg-leg and leg-body pairs (most of the model's pairs) cost " + ", ".join(
        f"{100 * (1 - ms[k] / ms[w]):.0f}% at {1000 * s[k]['physics']['timestep']:g} ms" for k, w in saved if w in ms)
        + " of an episode.")
    lines.append(f"- Validity: the finest setting finds {100 * s[finest]['valid_share']:.0f}% of the random gaits "
                 f"valid, FAST {100 * s[fast]['valid_share']:.0f}%; the lowest agreement of any setting is "
                 f"{100 * min(e['valid_agreement'] for e in s.values()):.0f}%"
                 + (" (random gaits all being valid, the agreement says little here)."
                    if all(e["valid_share"] == 1 for e in s.values()) else "."))
    lines.append("")
    return lines


def bench_section(doc: dict) -> list[str]:
    b = doc.get("sim_bench")
    if not b:
        return []
    before, after = b["before"], b["after"]
    return [
        "## `adapt sim bench`, before and after",
        "",
        f"`adapt sim bench --threads 1` (one core, 64 episodes, 3 repeats) run in the tree before the change of "
        f"FAST and in this one, interleaved, median of {before['rounds']} rounds each, {b['when']}; load "
        f"{b['load_before']:.2f} before and {b['load_after']:.2f} after:",
        "",
        "| | dt (ms) | episodes per s per core | us per step per core |",
        "|---|---|---|---|",
        f"| before | {1000 * before['timestep_s']:g} | {before['episodes_per_s']:.1f} | "
        f"{before['us_per_step_per_core']:.1f} |",
        f"| after | {1000 * after['timestep_s']:g} | {after['episodes_per_s']:.1f} | "
        f"{after['us_per_step_per_core']:.1f} |",
        "",
        f"After / before: {after['episodes_per_s'] / before['episodes_per_s']:.2f}x the episodes per second.",
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", default=str(JSON_PATH), help="checkpoint and results")
    parser.add_argument("--doc", default=str(DOC_PATH))
    parser.add_argument("--from-json", action="store_true", help="only rewrite the report from the JSON")
    parser.add_argument("--gaits", type=int, default=256)
    parser.add_argument("--tick-gaits", type=int, default=256, help="of the gaits, those run a tick off too")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats per setting")
    parser.add_argument("--retime", action="store_true", help="time the settings again")
    parser.add_argument("--quiet-load", type=float, default=1.0, help="wait for a load average below this to time")
    parser.add_argument("--quiet-wait", type=float, default=600, help="seconds to wait for it at most")
    parser.add_argument("--sim-bench-before", metavar="DIR", help="a tree to run `adapt sim bench` in, against this one")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds of `adapt sim bench`")
    args = parser.parse_args()
    doc = json.loads(Path(args.json).read_text()) if args.from_json else run(args)
    Path(args.doc).write_text(report(doc))
    print(f"wrote {args.doc}")


if __name__ == "__main__":
    main()
