from setuptools import find_packages, setup

package_name = "unitree_lowlevel"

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
    description="Unitree hg low-level messages: packing, CRC, motor slots, a fast CDR codec.",
    license="Apache-2.0",
)
