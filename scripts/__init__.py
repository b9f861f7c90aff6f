"""Command lines of acslam-gym: the main demo, paper reproductions, benchmarks, training."""
