"""The ROS contract every StyleG1 node is written against, below all nodes and the launcher.

``interfaces``: the topic / service / action table with QoS and the ready line; ``run``: the one node
entry point (init, signals, ready line, spin, bounded shutdown); ``params``: node options as declared ROS
parameters; ``realtime``: process placement for the control loop; ``messages``: conversions between the
core types and style_msgs (no rclpy needed for those).
"""
