"""Command-line tools: send_goal."""
