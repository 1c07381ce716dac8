from setuptools import find_packages, setup

package_name = "styleg1_bringup"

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
    description="Launch-less process graph, rosbag2 trial recording and bag reading for StyleG1.",
    license="Apache-2.0",
    # `ros2 run styleg1_bringup <name>` where a ROS install exists (colcon puts these in lib/styleg1_bringup/)
    entry_points={"console_scripts": [
            "demo = styleg1_bringup.demo:main",
            "trial = styleg1_bringup.trial:main",
            "trial_recorder = styleg1_bringup.recorder:main",
            "view = styleg1_bringup.view:main",
            "soak = styleg1_bringup.soak:main",
            "analysis = styleg1_bringup.analysis:main",
    ]},
)
