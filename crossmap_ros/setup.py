"""ament_python package: nodes install to lib/crossmap_ros so `ros2 run crossmap_ros <node>` works."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "crossmap_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The shipped model (crossmap_ros/weights/embedded: cmt/, speaker/, MODEL.md, metrics.json) goes with
    # the Python package, where model/shipped.py finds it, and to share/ for ROS users.
    package_data={PACKAGE: ["weights/*.md", "weights/embedded/*.md", "weights/embedded/*.json",
                            "weights/embedded/cmt/*", "weights/embedded/speaker/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.rviz") + glob("config/*.xml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/weights/embedded", glob(f"{PACKAGE}/weights/embedded/*.*")),
        (f"share/{PACKAGE}/weights/embedded/cmt", glob(f"{PACKAGE}/weights/embedded/cmt/*")),
        (f"share/{PACKAGE}/weights/embedded/speaker", glob(f"{PACKAGE}/weights/embedded/speaker/*")),
    ],
    install_requires=["setuptools"],
    # colcon runs `colcon test` with pytest only when the package declares it (else unittest, 0 tests).
    tests_require=["pytest"],
    extras_require={"test": ["pytest", "pytest-rerunfailures"]},
    zip_safe=True,
    maintainer="crossmap_ros developers",
    maintainer_email="crossmap@example.org",
    description="CrossMap Transformer instruction-following navigation for ROS 2.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "crossmap = crossmap_ros.cli:main",
            "map_server = crossmap_ros.nodes.map_server:main",
            "topo_map_server = crossmap_ros.nodes.map_server:main",
            "navigator = crossmap_ros.nodes.navigator:main",
            "speaker = crossmap_ros.nodes.speaker:main",
            "bringup = crossmap_ros.nodes.bringup:main",
            "graph_localizer = crossmap_ros.nodes.graph_localizer:main",
            "waypoint_bridge = crossmap_ros.nodes.waypoint_bridge:main",
            "robot_sim = crossmap_ros.nodes.robot_sim:main",
        ],
    },
)
