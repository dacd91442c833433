"""Jerk-limited trajectory planning and streaming for the three sliders (no ROS)."""
