from setuptools import find_packages, setup

package_name = "style_gen_node"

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
    description="StyleG1 generator: motion representation, models, sampler and service node.",
    license="Apache-2.0",
    # `ros2 run style_gen_node <name>` where a ROS install exists (colcon puts these in lib/style_gen_node/)
    entry_points={"console_scripts": [
            "style_gen_node = style_gen_node.node:main",
    ]},
)
