from setuptools import find_packages, setup

package_name = "flexlink_record"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="flexlink maintainers",
    maintainer_email="maintainers@flexlink.dev",
    description=(
        "Recording runs as rosbag2 MCAP bags, recovery, replay, reports, and the Foxglove bridge."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "foxglove_bridge = flexlink_record.foxglove_bridge_node:main",
            "recorder = flexlink_record.recorder_node:main",
            "replay = flexlink_record.replay_node:main",
        ],
    },
)
