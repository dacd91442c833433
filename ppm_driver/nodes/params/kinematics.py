"""Parameters of the ``kinematics`` node."""

from ppm_driver.nodes.params.spec import GEOMETRY

NODE_NAME = 'kinematics'
PARAMETERS = (GEOMETRY,)
