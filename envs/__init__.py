"""Gymnasium environments, wrappers and backends (simulated and real) of acslam-gym."""
