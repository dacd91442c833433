"""The servo layer knows nothing of simulation, ROS or kinematics (imports point one way)."""

import ast
import pathlib
import subprocess
import sys

FAKE_DRIVES = pathlib.Path(__file__).resolve().parents[2] / 'ppm_driver' / 'fake_drives'
FORBIDDEN = ('ppm_driver.fake_drives', 'rclpy', 'ppm_driver.kinematics', 'ppm_driver.motion')


def test_servo_imports_no_simulation_ros_or_kinematics() -> None:
    """Importing ppm_driver.servo (and its CLI) loads none of the forbidden packages."""
    code = ('import sys, ppm_driver.servo, ppm_driver.servo.cli; '
            f'print([m for m in sys.modules if m.startswith({FORBIDDEN!r})])')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip().splitlines()[-1] == '[]', result.stdout


def test_fake_drives_use_only_the_cia402_definitions_of_servo() -> None:
    """The fake drives' own imports from the servo layer are its CiA 402 definitions only."""
    imported = set()
    for path in FAKE_DRIVES.glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == 'ppm_driver.servo':
                imported.update(f'{node.module}.{alias.name}' for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module)
            elif isinstance(node, ast.Import):
                imported.update(alias.name for alias in node.names)
    from_servo = {name for name in imported if name.startswith('ppm_driver.servo')}
    assert from_servo == {'ppm_driver.cia402.profile'}, from_servo
