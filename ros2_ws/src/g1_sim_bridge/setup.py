from setuptools import find_packages, setup

package_name = "g1_sim_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="StyleG1 developers",
    maintainer_email="dev@styleg1.org",
    description="MuJoCo G1 simulator core (1 kHz PD, resets, pushes, domain randomisation) and its ROS bridge node.",
    license="Apache-2.0",
    # `ros2 run g1_sim_bridge <name>` where a ROS install exists (colcon puts these in lib/g1_sim_bridge/)
    entry_points={"console_scripts": [
            "g1_sim_bridge = g1_sim_bridge.node:main",
            "pose_commander = g1_sim_bridge.pose_commander:main",
            "unitree_sim = g1_sim_bridge.unitree_sim:main",
    ]},
)
