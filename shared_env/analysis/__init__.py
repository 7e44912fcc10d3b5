"""Tools over the environment: rollouts, metrics, the filter benchmark and its report,
teleop sessions and file writing.
"""
