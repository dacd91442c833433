# rosdep rules of ppm_driver for the keys that ROS's rosdistro database does not have.
#
# Add them to rosdep once per machine (then `rosdep update`), with the path of this file in
# your clone:
#   echo "yaml file://$PWD/rosdep/ppm_driver.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-ppm-driver.list
# Checked offline by test/distribution/test_rosdep_keys.py with ../shared/tools/rosdep-check.
# Key names follow the database's convention for PyPI packages: python3-<name>-pip.

# Ruckig's Python module (PyPI `ruckig`, community version). The ROS package `ruckig` is the
# C++ library only.
python3-ruckig-pip:
  debian:
    pip:
      packages: [ruckig]
  ubuntu:
    pip:
      packages: [ruckig]
