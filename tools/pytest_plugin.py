"""pytest fixtures for testing robot code against mocked hardware, or the real robot (``--robot-port``).

Installed with the package (entry point ``pytest11``), so any test in an environment that has it can ask
for these fixtures:

``robot_description``  the robot under test: ``--robot-config FILE``, else the test's
                       ``@pytest.mark.robot_description("arm" | "my_robot.toml")``; override the fixture
                       to build it some other way (return a path, a shipped name or a ``RobotDescription``)
``virtual_clock``      a ``hal.testing.VirtualClock``: the clock of everything emulated below
``emulated_chain``     a ``hal.testing.EmulatedChain`` of the description's servos, in memory
``fault_injector``     its ``FaultInjector``: drop, corrupt, delay replies, remove a servo, latch an error
``servo_bus``          a ``hal.ServoBus`` on the emulated chain, or on the real port with ``--robot-port``
``robot``              a ``hal.Robot`` (the description's safety layer) over ``servo_bus``
``pty_chain``          an ``EmulatedChain`` on wall time served on a pseudo-terminal (``pty_chain.port``)
``servo_port``         a serial port path: the pseudo-terminal's, or ``--robot-port``
``make_sim_robot``     a factory of ``sim.make_robot(...)`` robots, closed after the test
``sim_robot``          ``sim.make_robot(*args, **kwargs)`` of ``@pytest.mark.sim_robot(...)`` (default hexapod)

With ``--robot-port PORT`` (and ``--robot-config FILE`` for the robot's description) ``servo_bus``,
``robot`` and ``servo_port`` are the real robot's; tests that need the emulator (they ask for
``virtual_clock``, ``emulated_chain``, ``fault_injector`` or ``pty_chain``, or are marked
``@pytest.mark.emulator``) are skipped, and tests marked ``@pytest.mark.hardware`` run, which are
skipped where no port is given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

MARKERS = (
    "hardware: needs the real robot (runs only with --robot-port)",
    "emulator: needs the emulated servos (skipped with --robot-port)",
    "robot_description(spec): the robot the adapt fixtures emulate: a shipped name or a description file",
    "sim_robot(*args, **kwargs): the arguments of sim.make_robot for the sim_robot fixture",
)


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("adapt", "robot under test (adapt-robotics fixtures)")
    group.addoption("--robot-port", default=None, metavar="PORT",
                    help="run the robot fixtures on the real robot at this serial port (e.g. /dev/ttyUSB0); "
                         "emulator-only tests are skipped, @pytest.mark.hardware tests run")
    group.addoption("--robot-config", default=None, metavar="FILE",
                    help="the robot's description (TOML), for the real robot and the emulated one alike")


def pytest_configure(config: pytest.Config) -> None:
    for marker in MARKERS:
        config.addinivalue_line("markers", marker)


def _port(config: pytest.Config) -> str | None:
    return config.getoption("robot_port", default=None)


def pytest_runtest_setup(item: pytest.Item) -> None:
    port = _port(item.config)
    if port is None and item.get_closest_marker("hardware") is not None:
        pytest.skip("needs the real robot: run with --robot-port PORT (and --robot-config FILE)")
    if port is not None and item.get_closest_marker("emulator") is not None:
        pytest.skip(f"needs the emulated servos; the robot at {port} is under test")


def _needs_emulator(request: pytest.FixtureRequest) -> None:
    port = _port(request.config)
    if port is not None:
        pytest.skip(f"needs the emulated servos ({request.fixturename}); the robot at {port} is under test")


# --- the robot under test --------------------------------------------------------------------------


@pytest.fixture
def robot_description(request: pytest.FixtureRequest) -> Any:
    """``--robot-config``, else the test's ``robot_description`` marker."""
    config = request.config.getoption("robot_config", default=None)
    if config:
        return config
    marker = request.node.get_closest_marker("robot_description")
    if marker is None or not marker.args:
        pytest.fail("no robot to test: mark the test @pytest.mark.robot_description(\"arm\" or \"robot.toml\"), "
                    "override the robot_description fixture, or pass --robot-config FILE", pytrace=False)
    return marker.args[0]


def _description(request: pytest.FixtureRequest, spec: Any) -> Any:
    """The ``RobotDescription`` of ``--robot-config`` (it wins: the real robot is what it describes) or ``spec``."""
    from hal.testing import description_of

    return description_of(request.config.getoption("robot_config", default=None) or spec)


@pytest.fixture
def virtual_clock(request: pytest.FixtureRequest) -> Any:
    """Time that passes only when code waits: the clock of the emulated chain, its bus and its robot."""
    _needs_emulator(request)
    from hal.testing import VirtualClock

    return VirtualClock()


@pytest.fixture
def emulated_chain(request: pytest.FixtureRequest, robot_description: Any, virtual_clock: Any) -> Any:
    """The description's servos, emulated in memory on ``virtual_clock`` (``.place(pan=0.5)`` moves them)."""
    from hal.testing import EmulatedChain

    return EmulatedChain(_description(request, robot_description), clock=virtual_clock)


@pytest.fixture
def fault_injector(emulated_chain: Any) -> Any:
    """Faults on the emulated chain: ``drop``, ``corrupt``, ``delay``, ``remove``, ``latch``, ``clear``."""
    return emulated_chain.faults


@pytest.fixture
def servo_bus(request: pytest.FixtureRequest, robot_description: Any) -> Iterator[Any]:
    """The robot's servo bus: on the emulated chain, or on ``--robot-port``. Closed (torque off) afterwards."""
    port = _port(request.config)
    description = _description(request, robot_description)
    if port is None:
        bus = request.getfixturevalue("emulated_chain").bus()
    else:
        from hal.connect import open_bus
        from hal.interfaces import WallClock

        bus = open_bus(description, port, WallClock())
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def robot(request: pytest.FixtureRequest, robot_description: Any, servo_bus: Any) -> Iterator[Any]:
    """A ``hal.Robot`` over ``servo_bus`` with the description's safety rules, on the bus's clock (virtual
    when emulated). Torque is off after the test, whatever it did."""
    from hal.robot import Robot

    description = _description(request, robot_description)
    with Robot.from_description(description, servo_bus, clock=servo_bus.clock) as r:
        yield r


@pytest.fixture
def pty_chain(request: pytest.FixtureRequest, robot_description: Any) -> Iterator[Any]:
    """The description's servos on wall time, served on a pseudo-terminal at ``pty_chain.port`` (any serial
    client opens it; ``pty_chain.faults`` breaks it)."""
    _needs_emulator(request)
    from hal.interfaces import WallClock
    from hal.testing import EmulatedChain

    chain = EmulatedChain(_description(request, robot_description), clock=WallClock())
    server = chain.serve()
    try:
        yield chain
    finally:
        server.stop()


@pytest.fixture
def servo_port(request: pytest.FixtureRequest) -> str:
    """A serial port with the robot's servos on it: ``--robot-port``, else an emulator's pseudo-terminal."""
    port = _port(request.config)
    return port if port is not None else request.getfixturevalue("pty_chain").port


# --- simulation ------------------------------------------------------------------------------------


@pytest.fixture
def make_sim_robot() -> Iterator[Callable[..., Any]]:
    """``sim.make_robot(robot="hexapod", damage=None, reality_gap=None, seed=0, ...)``; every robot it made
    is closed after the test."""
    import sim

    made: list[Any] = []

    def make(*args: Any, **kwargs: Any) -> Any:
        made.append(sim.make_robot(*args, **kwargs))
        return made[-1]

    try:
        yield make
    finally:
        for r in made:
            r.close()


@pytest.fixture
def sim_robot(request: pytest.FixtureRequest, make_sim_robot: Callable[..., Any]) -> Any:
    """A simulated robot (MuJoCo behind the HAL): ``sim.make_robot`` with the ``sim_robot`` marker's arguments."""
    marker = request.node.get_closest_marker("sim_robot")
    args, kwargs = (marker.args, marker.kwargs) if marker is not None else ((), {})
    return make_sim_robot(*args, **kwargs)
