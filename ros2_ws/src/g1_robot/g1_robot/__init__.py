"""Unitree G1 robot table: import joint order, limits, motors and gains from here, never restate them."""
from g1_robot.robot import (  # noqa: F401
    ACTION_SCALE_RAD, CONTROL_PERIOD_S, DEFAULT_GAIN_SET, DEFAULT_ROOT_HEIGHT, END_EFFECTOR_BODIES, FOOT_BODIES, FOOT_SITES, FOOT_SOLE_POINTS, HAND_BODIES, IMU_SITE,
    JOINT_INDEX, JOINT_NAMES, MOTORS, NUM_JOINTS, ROOT_BODY, TORSO_BODY, UNITREE_MOTOR_INDEX, UNITREE_MOTOR_SLOTS, G1Table, mjcf_path,
    model_dir, robot_table,
)
