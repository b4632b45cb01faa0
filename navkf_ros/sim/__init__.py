"""
The simulated robot and its devices: used by fake_hardware, the benchmarks and the tests.

Nothing that runs on the robot imports this package (``core``, ``devices`` and every node
but ``fake_hardware``); ``test/test_layout.py`` checks it.
"""
