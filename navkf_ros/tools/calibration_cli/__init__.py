"""navkf_setup: the bring-up self-test and the guided calibrations (doc/calibration.md)."""
