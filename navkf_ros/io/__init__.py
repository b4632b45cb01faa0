"""I/O helpers shared by nodes and tests (pseudo-terminal endpoints)."""  # noqa: A005
