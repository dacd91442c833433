# rosdep rules of ppm_driver for the keys that ROS's rosdistro database does not have.
#
# Add them to rosdep once per machine (then `rosdep update`), with the path of this file in
# your clone:
#   echo "yaml file://$PWD/rosdep/ppm_driver.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-ppm-driver.list
# Checked offline by test/packaging/test_rosdep_keys.py with ../shared/tools/rosdep-check.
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

# python-can-remote (PyPI, by the author of canopen): one python-can bus shared by several
# processes through a websocket server on loopback. Ready for the servo layer's simulation
# across processes; a package.xml names it with <exec_depend>python3-can-remote-pip</...>.
python3-can-remote-pip:
  debian:
    pip:
      packages: [python-can-remote]
  ubuntu:
    pip:
      packages: [python-can-remote]
