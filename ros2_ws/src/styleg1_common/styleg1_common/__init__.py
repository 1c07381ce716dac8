"""The bottom of the StyleG1 tree: geometry and repository paths, numpy only.

Everything else (robot table, human-motion library, ROS contract, nodes, training) may import this package;
it imports nothing of StyleG1's.
"""
