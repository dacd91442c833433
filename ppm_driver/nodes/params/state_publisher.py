"""Parameters of the ``state_publisher`` node."""

from ppm_driver.nodes.params.spec import GEOMETRY, ParamSpec, STATE_RATE

NODE_NAME = 'state_publisher'
PARAMETERS = (
    GEOMETRY,
    STATE_RATE,
    ParamSpec('rates.markers_hz', 10.0, 'Publishing rate [Hz] of markers (RViz).',
              value_range=(0.1, 100.0)),
    ParamSpec('rates.diagnostics_hz', 2.0, 'Publishing rate [Hz] of /diagnostics.',
              value_range=(0.1, 100.0)),
    ParamSpec('frame_id', 'ppm_base',
              'Frame of platform_pose, platform_state and markers: the base frame of the '
              'mechanism (x across the rails, y along them, z up; metres).'),
)
