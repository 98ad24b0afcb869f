# rosdep keys that resolve on a stock ROS 2 Jazzy install (Ubuntu 24.04), as recorded from
# ros/rosdistro: jazzy/distribution.yaml (ROS packages), rosdep/python.yaml (python3-*),
# for the dependencies of this repository's two package.xml files. test/test_package.py checks
# that every dependency in them is one of these (or a package of this repository), so that
# `rosdep check --from-paths src --ignore-src` lists nothing unknown.
# Update this list only from rosdistro itself, with where the key was seen.
ros_packages:            # jazzy/distribution.yaml
  - ament_cmake
  - ament_index_python
  - builtin_interfaces
  - diagnostic_msgs
  - diagnostic_updater   # diagnostics repo; provides the Python module diagnostic_updater
  - geometry_msgs
  - launch
  - launch_ros
  - nav_msgs
  - rcl_interfaces
  - rclpy
  - rosgraph_msgs
  - rosidl_default_generators
  - rosidl_default_runtime
  - rosidl_interface_packages   # a member_of_group, not a key
  - rviz2
  - sensor_msgs
  - std_msgs
  - std_srvs
  - tf2_ros_py           # geometry2; the Python module tf2_ros (tf2_ros is the C++ package)
  - visualization_msgs
system_keys:             # rosdep/python.yaml
  - python3-hypothesis
  - python3-matplotlib
  - python3-numpy
  - python3-pytest
  - python3-rosbags-pip  # pip: rosbags
  - python3-scipy
  - python3-tqdm
  - python3-yaml
# Checked and NOT usable as a dependency of this package:
not_usable:
  gtsam: >-
    the key resolves to ros-jazzy-gtsam, a C++-only build (4.2.0, no Python bindings: its
    debian/rules do not enable GTSAM_BUILD_PYTHON), so `import gtsam` fails; pip install gtsam
  python3-rich: no such key in rosdep/python.yaml; pip install rich
  evo: no rosdep key; pip install evo (evaluation only)
  python3-numba: >-
    rosdep/python.yaml resolves it for Ubuntu bionic and focal only, not noble (Jazzy);
    pip install numba
