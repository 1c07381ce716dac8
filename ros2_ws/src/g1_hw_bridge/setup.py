from setuptools import find_packages, setup

package_name = "g1_hw_bridge"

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
    description="The G1 hardware path: the hardware bridge node and its safety machine over Unitree hg low-level messages, packed and CRC-checked as the robot does.",
    license="Apache-2.0",
    # `ros2 run g1_hw_bridge <name>` where a ROS install exists (colcon puts these in lib/g1_hw_bridge/)
    entry_points={"console_scripts": [
            "g1_hw_bridge = g1_hw_bridge.node:main",
    ]},
)
