"""Trajectory generation and (later) catch planning: quintic segments, measures, catch planner."""
