"""Command-line programs: bring-up, supervisor, goals, record and replay, calibration."""
