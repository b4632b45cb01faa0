"""The ROS 2 nodes (one module per executable) and what they share."""
