"""Parameters of the ``servo_interface`` node, its simulation (``sim.*``) included."""

from ppm_driver.nodes.params.spec import GEOMETRY, ParamSpec, STATE_RATE

NODE_NAME = 'servo_interface'

SIM_PARAMETERS = (
    ParamSpec('sim.enabled', False,
              'Simulation: fake CiA 402 drives in a child process, on a free vcan interface '
              'or the ppm_ipc bus, with the servo_sim configuration unless servo_config names '
              'another.'),
    ParamSpec('sim.initial_pose', 'home',
              'Simulation: named pose of the geometry at whose joints the fake drives start '
              '(and where their homing ends).'),
)

PARAMETERS = (
    ParamSpec('servo_config', '',
              'Servo configuration: a shipped name (config/<name>.yaml: servo, servo_sim) or a '
              'path; scaling, software limits, homing, timeouts and supervision of the drives. '
              'Empty: servo, or servo_sim with sim.enabled.'),
    ParamSpec('bus.interface', '',
              'python-can interface (socketcan on the cell PC; ppm_ipc for the cross-process '
              'simulation bus); empty: as in servo_config (in simulation: socketcan on a free '
              'vcan interface, else ppm_ipc).'),
    ParamSpec('bus.channel', '',
              'python-can channel (can0, vcan0; any name with ppm_ipc); empty: as in '
              'servo_config (in simulation: the vcan interface claimed, or a ppm_ipc channel '
              'of this process and namespace).'),
    ParamSpec('bus.bitrate', 0, 'CAN bitrate [bit/s]; 0: as in servo_config.',
              value_range=(0, 1_000_000)),
    ParamSpec('drives.node_ids', [1, 2, 3],
              'CANopen node IDs of the drives of sliders y1, y2, y3 (1..127, distinct).',
              value_range=(1, 127), length=3),
    ParamSpec('drives.following_error_limit', 0.0,
              'Following error window [m] of every drive (0x6065, and the master\'s own check); '
              '0: as in servo_config (in simulation: the simulation\'s window).',
              value_range=(0.0, 1.0)),
    ParamSpec('rates.sync_hz', 0.0,
              'SYNC rate [Hz] of the bus (cyclic synchronous position: one setpoint per SYNC); '
              '0: 1 / cycle_time of servo_config (in simulation: the simulation\'s rate).',
              value_range=(0.0, 4000.0)),
    STATE_RATE,
    ParamSpec('autostart', False,
              'Configure and activate (enable) the drives at start instead of waiting for a '
              'lifecycle manager.'),
    GEOMETRY,
) + SIM_PARAMETERS
