"""Policies for the acslam-gym envs: the scripted explorer, baselines, learned agents."""
