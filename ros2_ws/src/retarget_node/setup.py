from setuptools import find_packages, setup

package_name = "retarget_node"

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
    description="Human motion (SMPL-22) to Unitree G1 29-DoF references: Pinocchio IK under joint limits, "
                "planted feet, feasibility filter, batch cache and the ROS node.",
    license="Apache-2.0",
    # `ros2 run retarget_node <name>` where a ROS install exists (colcon puts these in lib/retarget_node/)
    entry_points={"console_scripts": [
            "retarget_node = retarget_node.node:main",
    ]},
)
