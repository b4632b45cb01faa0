"""What runs on the robot, sans I/O: the devices' codecs, link state machines and logic."""
