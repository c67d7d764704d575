"""Trajectory generation and catch planning: quintic segments, the selection measures and tables,
the strategies (`strategy`, `strategies/`) and the planner that tries them (`planner`)."""
