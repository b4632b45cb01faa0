"""Fixtures shared by the tests: an isolated ROS domain and a probe context."""

import fcntl
import os
import signal
import sys
import tempfile
import time

from process_modes import PROCESS_MODES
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


@pytest.fixture(params=PROCESS_MODES)
def process_mode(request):
    """Give each process mode in turn (process_modes.py; the test runs once per mode)."""
    return request.param


# The scheduling reads the test files' markers (registered in setup.cfg), not lists of
# file names here:
#
# - ``slow(seconds=S)``: a file among the suite's longest (real processes waiting on real
#   time), ``S`` its measured total (``--durations=0`` summed per file; the date is in
#   doc/development.md). Slow files are collected first, longest first, so that
#   ``pytest-xdist --dist loadfile`` (scripts/run_tests.sh) starts them at once on
#   separate workers instead of leaving one of them for the end. A file without the
#   marker keeps its place after them; a stale figure only costs time, never a result.
#   With the system files limited to a few at once, a system file follows work that
#   needs no slot on each worker where it can.
# - ``system``: a file that runs a whole system in real time (fake_hardware and the
#   robot's nodes, about one core each on this package's rates). Three at once on a
#   2-core machine starve each other's nodes (the measurement: doc/development.md#tests),
#   so at most NAVKF_TEST_SYSTEMS (default 2) of these files run at once on the
#   machine, across pytest workers and runs (a lock file per slot in the temporary
#   folder, like the domain ids); a worker waits for a slot before the file's first
#   test, outside that test's timeout.
# - ``process``: starts processes, opens ports or spins nodes over real DDS (not used
#   for scheduling; ``-m "not process"`` runs the pure tests alone).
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
    """Hold a system slot from a ``system`` file's first test to its last."""
    name = str(item.path)
    if item.get_closest_marker('system') is not None and _slot['file'] != name:
        _free_system_slot()
        _take_system_slot(name)
    yield
    if _slot['file'] is not None and (nextitem is None or str(nextitem.path) != _slot['file']):
        _free_system_slot()


def slow_seconds(item) -> float:
    """Return the measured seconds of a ``slow`` item's file (0 for a file not marked)."""
    marker = item.get_closest_marker('slow')
    if marker is None:
        return 0.0
    return float(marker.kwargs.get('seconds', 0.0))


def start_order(files, workers: int, slots: int):
    """
    Return ``files`` (``(name, seconds, is_system)``) in the order they should start.

    Longest first, on ``workers`` workers each taking the next file when it is free
    (pytest-xdist ``--dist loadfile``), except that a system file waits while ``slots``
    of them run: the worker takes the longest file that needs no slot instead.
    """
    pending = sorted(files, key=lambda f: -f[1])
    free_at = [0.0] * max(1, workers)
    running = []   # end times of the system files started
    order = []
    while pending:
        k = min(range(len(free_at)), key=free_at.__getitem__)
        now = free_at[k]
        busy = sum(1 for end in running if end > now)
        pick = next((f for f in pending if not f[2] or busy < slots), None)
        if pick is None:   # only system files left and no slot: wait for one to end
            free_at[k] = min(end for end in running if end > now)
            continue
        pending.remove(pick)
        order.append(pick)
        free_at[k] = now + pick[1]
        if pick[2]:
            running.append(now + pick[1])
    return order


def pytest_collection_modifyitems(session, config, items):
    """Put the slow files first, in :func:`start_order` (the order inside a file is kept)."""
    files = {}
    for item in items:
        files.setdefault(str(item.path), (str(item.path), slow_seconds(item),
                                          item.get_closest_marker('system') is not None))
    slow = [f for f in files.values() if f[1] > 0.0]
    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    rank = {f[0]: k for k, f in enumerate(start_order(slow, workers, _system_slots()))}
    items.sort(key=lambda item: rank.get(str(item.path), len(rank)))
