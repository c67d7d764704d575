"""Perception: stereo cameras and (later) image sources, color tracking and triangulation."""
