from setuptools import find_packages, setup

package_name = "tracker_node"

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
    description="StyleG1 tracker: reference-preview policy and tracking node.",
    license="Apache-2.0",
    # `ros2 run tracker_node <name>` where a ROS install exists (colcon puts these in lib/tracker_node/)
    entry_points={"console_scripts": [
            "tracker_node = tracker_node.node:main",
    ]},
)
