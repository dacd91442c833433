"""Session-wide test settings.

DDS discovery must never leave this machine, and parallel test runs must not see each other:
every test process (and every subprocess it starts, which inherits the environment) uses
loopback-only discovery and a ROS domain of its own.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
