"""Fixtures shared by the tests: an isolated ROS domain and a probe context."""

import os
import signal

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
SLOW_FILES_FIRST = (
    'test_bench_system.py',
    'test_calibration_system.py',
    'test_system.py',
    'test_motor_bridge_node.py',
    'test_record_replay_system.py',
    'test_table2_paper.py',
    'test_gyro_driver_node.py',
    'test_bringup.py',
    'test_estimators_bench.py',
    'test_quadratic_controller_node.py',
    'test_lint.py',
)


def pytest_collection_modifyitems(session, config, items):
    """Put the slowest files first (a stable sort: the order inside a file is kept)."""
    rank = {name: k for k, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(os.path.basename(str(item.path)), len(rank)))
