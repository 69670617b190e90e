from setuptools import find_packages, setup

package_name = "flexlink_ros"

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
    description="The rclpy plumbing every flexlink node shares (QoS, parameters, main()).",
    license="Apache-2.0",
)
