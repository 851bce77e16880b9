"""Demonstrations (and assembly runs) as a dataset of episodes: the folder and its index, the
episode tools, and exports to LeRobot v3, robomimic and MCAP."""
