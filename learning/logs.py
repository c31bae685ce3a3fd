"""Trial logs: every trial a command runs on a robot, in one file that loads with one call.

A log is a zip archive in numpy's ``.npz`` layout (so ``np.load(path)`` opens it too)::

    log.json                     format, version, command, its options, when it was written
    trials/0003/info.json        how trial 3 ran: robot, joints, robot clock at its start, settle at the
                                 neutral pose, episode length and period, wall time, whether the robot was
                                 set back on its feet first, controller parameters
    trials/0003/<array>.npy      command_times, commands (what the safety layer sent), timestamps (s from the
                                 episode's start), joint_positions, poses (x, y, yaw), sensed.<reading>
    trials/0003/scores-0.json    what the command measured of it (score, cell, prediction, ...)

Each trial is appended when it ends, and the archive is closed after each write, so a run that is
interrupted keeps every finished trial. ``load(path)`` gives the trials as numpy arrays,
``load(path).frame()`` one pandas DataFrame with a row per control tick, and ``replay`` runs a logged
trial's commands again on any ``hal.Robot``.

Why this format: numpy is already every user's dependency, the arrays load without decoding one message
per tick, and the file is one ordinary zip. MCAP (with a viewer, Foxglove) or rerun would add compiled
dependencies and a schema layer for data that is a handful of arrays per trial.
"""

from __future__ import annotations

import json
import math
import os
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.episode import Trial, observing, run_trial, tick_schedule
from hal.errors import MISSING, AdaptError, ConfigurationError
from hal.robot import Robot

FORMAT = "adapt-trial-log"
VERSION = 1
HEADER = "log.json"
ARRAYS = ("command_times", "commands", "timestamps", "joint_positions", "poses")


def _plain(value: Any) -> Any:
    """numpy values, tuples and paths as JSON values; NaN and infinities as null."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return str(value)


class LogWriter:
    """Writes a trial log; inside ``with`` it records every ``controllers.run_trial`` that ends.

    ``annotate`` adds what the command measured to a trial (the last one by default) once it knows it.
    An existing file is refused: a log is the record of one run.
    """

    def __init__(self, path: str | os.PathLike[str], command: str, metadata: Mapping[str, Any] | None = None):
        self.path = Path(path)
        if self.path.exists():
            raise AdaptError(f"{self.path} exists", "choose another log file, or remove that one")
        self.count = 0
        self._notes: dict[int, int] = {}
        self._stack = ExitStack()
        header = {"format": FORMAT, "version": VERSION, "command": command,
                  "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "metadata": dict(metadata or {})}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with zipfile.ZipFile(self.path, "w", zipfile.ZIP_DEFLATED) as archive:
                archive.writestr(HEADER, json.dumps(_plain(header), indent=1))
        except OSError as exc:
            raise AdaptError(f"cannot write the log {self.path}: {exc.strerror or exc}",
                             "choose a writable path") from None

    def record(self, robot: Robot, controller: Callable[[float], np.ndarray], trial: Trial) -> int:
        """Append one trial; returns its index in the log."""
        index = self.count
        trajectory = trial.trajectory
        arrays = {name: getattr(trajectory, name, None) for name in ARRAYS[1:]}
        commands = arrays["commands"]
        if commands is not None and math.isfinite(trial.duration):
            starts = tick_schedule(trial.duration, trial.period)[0]
            if len(starts) == len(commands):
                arrays["command_times"] = starts
        for key, value in (getattr(trajectory, "sensed", None) or {}).items():
            arrays[f"sensed.{key}"] = value
        params = getattr(controller, "params", None)
        info = {"index": index, "robot": robot.name, "kind": robot.kind, "joints": list(robot.joint_names),
                "started": trial.started, "settle": trial.settle, "neutral": trial.neutral,
                "duration": trial.duration, "period": trial.period, "robot_seconds": trial.robot_seconds,
                "wall_seconds": trial.wall_seconds, "righted": trial.righted, "controller": type(controller).__name__,
                "params": np.asarray(params, dtype=float) if params is not None else None}
        with self._open() as archive:
            base = f"trials/{index:04d}/"
            archive.writestr(base + "info.json", json.dumps(_plain(info), indent=1))
            for name, value in arrays.items():
                if value is None:
                    continue
                with archive.open(base + name + ".npy", "w") as out:
                    np.lib.format.write_array(out, np.asarray(value), allow_pickle=False)
        self.count += 1
        return index

    def annotate(self, index: int | None = None, **fields: Any) -> None:
        """Add ``fields`` (a score, the map cell, a prediction) to trial ``index`` (default: the last)."""
        if index is None:
            index = self.count - 1
        if not 0 <= index < self.count:
            raise IndexError(f"the log holds {self.count} trials, not trial {index}")
        k = self._notes.get(index, 0)
        self._notes[index] = k + 1
        with self._open() as archive:
            archive.writestr(f"trials/{index:04d}/scores-{k}.json", json.dumps(_plain(fields)))

    def _open(self) -> zipfile.ZipFile:
        try:
            return zipfile.ZipFile(self.path, "a", zipfile.ZIP_DEFLATED)
        except OSError as exc:
            raise AdaptError(f"cannot append to the log {self.path}: {exc.strerror or exc}",
                             "check the disk and the file") from None

    def __enter__(self) -> LogWriter:
        self._stack.enter_context(observing(self.record))
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()


# --- reading ----------------------------------------------------------------------------------------


class RecordedCommands:
    """A logged trial's commands as a controller: at episode time ``t``, the command sent at the last tick
    at or before ``t``."""

    def __init__(self, times: np.ndarray, commands: np.ndarray):
        self.times = np.asarray(times, dtype=float)
        self.commands = np.asarray(commands, dtype=float)

    def __call__(self, t: float) -> np.ndarray:
        k = int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1
        return self.commands[min(max(k, 0), len(self.commands) - 1)].copy()


@dataclass
class LoggedTrial:
    """One trial of a log: how it ran (``info``), its arrays, and what the command measured (``scores``)."""

    index: int
    info: dict[str, Any]
    arrays: dict[str, np.ndarray]
    scores: dict[str, Any] = field(default_factory=dict)

    def _array(self, name: str) -> np.ndarray:
        if name not in self.arrays:
            raise ConfigurationError(f"trial {self.index}", name, MISSING, "an array the trial recorded")
        return self.arrays[name]

    @property
    def command_times(self) -> np.ndarray:
        return self._array("command_times")

    @property
    def commands(self) -> np.ndarray:
        return self._array("commands")

    @property
    def timestamps(self) -> np.ndarray:
        return self._array("timestamps")

    @property
    def joint_positions(self) -> np.ndarray:
        return self._array("joint_positions")

    @property
    def poses(self) -> np.ndarray:
        return self._array("poses")

    @property
    def sensed(self) -> dict[str, np.ndarray]:
        return {k.split(".", 1)[1]: v for k, v in self.arrays.items() if k.startswith("sensed.")}

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.info.get("joints") or ())

    @property
    def score(self) -> float | None:
        """The score the command gave the trial (None where it gave none, or nothing was measured)."""
        return self.scores.get("score")

    def controller(self) -> RecordedCommands:
        return RecordedCommands(self.command_times, self.commands)


@dataclass
class TrialLog:
    """A loaded log: ``header`` (command, options) and ``trials``, in the order they ran."""

    path: Path
    header: dict[str, Any]
    trials: list[LoggedTrial]

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self) -> Iterator[LoggedTrial]:
        return iter(self.trials)

    def __getitem__(self, index: int) -> LoggedTrial:
        return self.trials[index]

    def trial(self, index: int) -> LoggedTrial:
        """Trial ``index``, refused with the range when the log has no such trial."""
        if not 0 <= index < len(self.trials):
            raise ConfigurationError(str(self.path), "trial", index,
                                     f"a trial in 0..{len(self.trials) - 1}" if self.trials else "a trial (it has none)")
        return self.trials[index]

    def columns(self) -> dict[str, np.ndarray]:
        """Every control tick of every trial as columns of equal length: ``trial``, ``t``,
        ``command.<joint>``, ``position.<joint>``, ``x``, ``y``, ``yaw``, and each trial's numeric scores
        repeated on its rows (``pandas.DataFrame(log.columns())``)."""
        parts: list[dict[str, np.ndarray]] = []
        for tr in self.trials:
            n = len(tr.arrays.get("timestamps", ()))
            part: dict[str, np.ndarray] = {"trial": np.full(n, tr.index), "t": tr.arrays.get("timestamps", np.empty(0))}
            for name, prefix in (("commands", "command"), ("joint_positions", "position")):
                values = tr.arrays.get(name)
                if values is not None and len(values) == n:
                    for j, joint in enumerate(tr.joint_names):
                        part[f"{prefix}.{joint}"] = values[:, j]
            poses = tr.arrays.get("poses")
            if poses is not None and len(poses) == n:
                part.update(x=poses[:, 0], y=poses[:, 1], yaw=poses[:, 2])
            for key, value in tr.scores.items():
                if value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)):
                    part[key] = np.full(n, np.nan if value is None else float(value))
            parts.append(part)
        keys = list(dict.fromkeys(k for p in parts for k in p))
        return {k: np.concatenate([p[k] if k in p else np.full(len(p["t"]), np.nan) for p in parts])
                if parts else np.empty(0) for k in keys}

    def frame(self) -> Any:
        """``columns()`` as a pandas DataFrame (pandas is not a dependency: install it to use this)."""
        try:
            import pandas
        except ImportError:
            raise AdaptError("TrialLog.frame needs pandas", "pip install pandas, or use log.columns()") from None
        return pandas.DataFrame(self.columns())


def load(path: str | os.PathLike[str]) -> TrialLog:
    """Read a log written by ``--log`` (or ``LogWriter``)."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ConfigurationError(source, "file", MISSING, "an existing trial log (written by --log)")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if HEADER not in names:
                raise ConfigurationError(source, HEADER, MISSING, "a trial log written by --log")
            header = json.loads(archive.read(HEADER))
            if header.get("format") != FORMAT:
                raise ConfigurationError(source, "format", header.get("format"), repr(FORMAT))
            if not isinstance(header.get("version"), int) or header["version"] > VERSION:
                raise ConfigurationError(source, "version", header.get("version"), f"a version up to {VERSION}",
                                         "update the package to read logs of newer versions")
            trials = []
            for index in sorted({int(n.split("/")[1]) for n in names if n.startswith("trials/")}):
                base = f"trials/{index:04d}/"
                info = json.loads(archive.read(base + "info.json"))
                arrays = {n[len(base):-4]: np.lib.format.read_array(archive.open(n), allow_pickle=False)
                          for n in sorted(names) if n.startswith(base) and n.endswith(".npy")}
                scores: dict[str, Any] = {}
                k = 0
                while base + f"scores-{k}.json" in names:
                    scores.update(json.loads(archive.read(base + f"scores-{k}.json")))
                    k += 1
                trials.append(LoggedTrial(index, info, arrays, scores))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:
        raise ConfigurationError(source, "archive", str(exc), "a readable trial log (a zip archive)",
                                 "a log cut short by a crash keeps the trials before the crash only if it "
                                 "was closed after them") from None
    return TrialLog(path, header, trials)


def replay(trial: LoggedTrial, robot: Robot, settle: float | None = None) -> Trial:
    """Send a logged trial's commands again on ``robot``: through its safety layer, at the recorded times,
    after holding the recorded neutral pose for the recorded settle (or ``settle``) seconds."""
    if trial.joint_names and tuple(trial.joint_names) != tuple(robot.joint_names):
        raise ConfigurationError(f"trial {trial.index}", "joints", list(trial.joint_names),
                                 f"the joints of {robot.name}: {list(robot.joint_names)}",
                                 "replay a trial on the kind of robot that ran it")
    info = trial.info
    neutral = info.get("neutral")
    hold = float(info.get("settle") or 0.0) if settle is None else settle
    duration = info.get("duration")
    if duration is None:
        raise ConfigurationError(f"trial {trial.index}", "duration", None, "the recorded episode length")
    return run_trial(robot, trial.controller(), float(duration), float(info.get("period")), hold,
                     None if neutral is None else np.asarray(neutral, dtype=float))
