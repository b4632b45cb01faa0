"""Fixtures shared by the tests: an isolated ROS domain and a probe context."""

import fcntl
import os
import signal
import sys
import tempfile
import time

import pytest

# Every test process and every child it starts discovers peers on this machine only.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

# A test command started in the background by a non-interactive shell has SIGINT ignored,
# and an ignored signal is inherited through exec: the bring-up scripts started by the
# tests could then never see the Ctrl-C the tests send them (bash cannot trap a signal
# ignored at its start). A handler, unlike SIG_IGN, is reset to the default at exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True)
def _release_domain_ids():
    """Free the ROS domain ids a test claimed (harness.unique_domain_id) after it."""
    yield
    from harness import release_domain_ids
    release_domain_ids()


@pytest.fixture
def domain_id():
    """Give the test a ROS_DOMAIN_ID of its own."""
    from harness import unique_domain_id
    return unique_domain_id()


@pytest.fixture
def ros(domain_id):
    """Give a private rclpy context on ``domain_id``, spun in the background, closed after."""
    from harness import RosTestContext
    ctx = RosTestContext(domain_id)
    try:
        yield ctx
    finally:
        ctx.close()


@pytest.fixture
def scratch(tmp_path):
    """Give a short temporary folder for symlinks and logs (removed by pytest)."""
    return str(tmp_path)


#: Test files that take longest (real processes waiting on real time), measured with
#: ``--durations=0`` and summed per file, longest first. They are collected first so that
#: ``pytest-xdist --dist loadfile`` (scripts/run_tests.sh) starts them at once on separate
#: workers instead of leaving one of them for the end. A file not named here keeps its
#: place after these; a stale list only costs time, never a result.
#: With SYSTEM_FILES limited to SYSTEM_SLOTS at once, a system file follows work that
#: needs no slot on each worker where it can.
SLOW_FILES_FIRST = (
    'test_bench_system.py',
    'test_calibration_system.py',
    'test_motor_bridge_node.py',
    'test_table2_paper.py',
    'test_system.py',
    'test_gyro_driver_node.py',
    'test_record_replay_system.py',
    'test_estimators_bench.py',
    'test_bringup.py',
    'test_quadratic_controller_node.py',
    'test_estop_fake_hardware.py',
    'test_motor_bridge_estop.py',
    'test_controller_estop.py',
    'test_lint.py',
)

#: Test files that run whole systems in real time (fake_hardware and the robot's nodes,
#: about one core each on this package's rates). Three at once on a 2-core machine starve
#: each other's nodes: measured, three bring-ups and a busy core, 8 of 18 goals ABORTED
#: at the 0.29 deg tolerance (the final heading pulses need their timing); two at once
#: with a busy core: 18 of 18 (two bring-ups, 12 goals) reached. So at most
#: NAVKF_TEST_SYSTEMS (default 2) of these files run at once on the machine, across
#: pytest workers and runs (a lock file per slot in the temporary folder, like the
#: domain ids); a worker waits for a slot before the file's first test, outside that
#: test's timeout.
SYSTEM_FILES = (
    'test_bench_system.py',
    'test_bringup.py',
    'test_calibration_system.py',
    'test_record_replay_system.py',
    'test_system.py',
)
SYSTEM_SLOT_WAIT_S = 1800.0
_slot = {'file': None, 'lock': None}


def _system_slots() -> int:
    value = os.environ.get('NAVKF_TEST_SYSTEMS', '2')
    try:
        return max(1, int(value))
    except ValueError:
        raise pytest.UsageError(f'NAVKF_TEST_SYSTEMS must be a whole number, got {value!r}')


def _take_system_slot(name: str) -> None:
    """Lock one of the machine's system slots for test file ``name`` (waits for one)."""
    slots = _system_slots()
    deadline = time.monotonic() + SYSTEM_SLOT_WAIT_S
    while True:
        for k in range(slots):
            lock = open(os.path.join(tempfile.gettempdir(), f'navkf_ros_system_slot_{k}.lock'),
                        'a')
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                lock.close()
                continue
            _slot.update(file=name, lock=lock)
            return
        if time.monotonic() > deadline:
            # a holder that never ends has its own timeouts; do not hang the run here
            print(f'conftest: no system slot free after {SYSTEM_SLOT_WAIT_S:.0f} s: '
                  f'{name} runs without one', file=sys.stderr)
            return
        time.sleep(0.2)


def _free_system_slot() -> None:
    if _slot['lock'] is not None:
        _slot['lock'].close()
    _slot.update(file=None, lock=None)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    """Hold a system slot from a system file's first test to its last (see SYSTEM_FILES)."""
    name = os.path.basename(str(item.path))
    if name in SYSTEM_FILES and _slot['file'] != name:
        _free_system_slot()
        _take_system_slot(name)
    yield
    if _slot['file'] is not None and (
            nextitem is None or os.path.basename(str(nextitem.path)) != _slot['file']):
        _free_system_slot()


def pytest_collection_modifyitems(session, config, items):
    """Put the slowest files first (a stable sort: the order inside a file is kept)."""
    rank = {name: k for k, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(os.path.basename(str(item.path)), len(rank)))
