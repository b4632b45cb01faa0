"""
The robot's two process layouts, for the system tests (issue 27).

``separate``: one process per node (the bring-up scripts' default); ``single``: the
robot's nodes in one ``navkf_robot`` process (``--single-process``). A system test that
is the same in both takes conftest's ``process_mode`` fixture (or, for a module's shared
run, a fixture with ``params=PROCESS_MODES``) and runs once in each.
"""

from typing import List

PROCESS_MODES = ('separate', 'single')


def mode_flags(mode: str) -> List[str]:
    """Return the bring-up scripts' and navkf_bench's flags for a process mode."""
    return ['--single-process'] if mode == 'single' else []
