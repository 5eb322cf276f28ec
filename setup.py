"""balancing_ros: ROS 2 optimisation service for the balancing design of robot manipulators."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "balancing_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.urdf")),
        (f"share/{PACKAGE}/msg_defs/msg", glob("msg_defs/msg/*.msg")),
    ],
    package_data={PACKAGE: ["py.typed"]},
    install_requires=[
        "setuptools",
        "numpy",
        "scipy",
        "pymoo",
        "rosbags",
        "matplotlib",
        "PyYAML",
        "pin",
    ],
    extras_require={
        "test": ["pytest", "hypothesis", "mcap", "example-robot-data", "ruff", "mypy"],
        "bench": ["mealpy"],
    },
    zip_safe=True,
    maintainer="balancing_ros maintainers",
    maintainer_email="maintainers@balancing-ros.org",
    description="Optimisation service for spring and counterweight balancing of robot arms.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "balancing-model-node = balancing_ros.nodes.entry:model_node",
            "balancing-optimizer-node = balancing_ros.nodes.entry:optimizer_node",
            "balancing-recorder = balancing_ros.nodes.entry:recorder_node",
            "balancing-launch = balancing_ros.cli.launch:main",
            "balancing-run = balancing_ros.cli.run:main",
            "balancing-replay = balancing_ros.cli.replay:main",
            "balancing-report = balancing_ros.cli.report:main",
            "balancing-campaign = balancing_ros.cli.campaign.cli:main",
        ],
    },
)
