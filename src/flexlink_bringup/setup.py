from glob import glob

from setuptools import find_packages, setup

package_name = "flexlink_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        (
            "share/" + package_name + "/config",
            glob("config/*.yaml") + glob("config/*.json") + glob("config/*.xml"),
        ),
        ("share/" + package_name + "/config/gains", glob("config/gains/*.yaml")),
        ("share/" + package_name + "/config/scenarios", glob("config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="flexlink maintainers",
    maintainer_email="maintainers@flexlink.dev",
    description="Launch files, presets and gains, and the flexlink command line.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "flexlink = flexlink_bringup.cli:main",
        ],
    },
)
