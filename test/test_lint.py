"""Lint as tests: ament_flake8 and ament_pep257 over the package and the tests."""

import os

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = [os.path.join(REPO, p) for p in ('navkf_ros', 'test', 'setup.py')]


@pytest.mark.timeout(180)
@pytest.mark.linter
def test_flake8():
    """The code follows the ROS 2 flake8 rules (Google import order, quotes, 99 cols)."""
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


@pytest.mark.timeout(180)
@pytest.mark.linter
def test_pep257():
    """Every public module, class and function has a conforming docstring."""
    from ament_pep257.main import main
    rc = main(argv=PATHS)
    assert rc == 0, 'Found docstring style errors'
