"""Process-wide settings a process that runs the servo layer takes from its servo configuration.

The servo library never changes process-wide state itself (see servo.DriveSystem); the entry
points that run it (bringup, servo_interface) apply these once the configuration is loaded.
"""

from ppm_driver import servo
from ppm_driver.rt import set_switch_interval


def apply_process_settings(config: 'servo.ServoConfig') -> None:
    """Apply ``config``'s process-wide settings to this process.

    ``python_switch_interval`` [s] (0 leaves the interpreter's, 5 ms by default): how long a
    thread may hold the interpreter lock while another waits; the SYNC, CAN and streaming
    threads must not wait milliseconds for it.
    """
    set_switch_interval(config.python_switch_interval)
