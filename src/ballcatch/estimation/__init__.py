"""Estimation: throw trigger, the paper's recursive least squares, a drag-aware EKF, bounces."""
