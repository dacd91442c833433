"""docs/parameters.md is what the nodes declare: generated, and failing here when stale."""

import importlib.util
import re
from typing import Dict, List

from .packaging_helpers import REPO
import pytest
import rclpy
from rclpy.node import Node

from ppm_driver import kinematics
from ppm_driver.nodes.params import state_publisher
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.spec import declare_parameters, NODE_OPTIONS, ParamSpec

#: Declared by rclpy on every node, not by ours.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def load_generator():
    """Return tools/gen_parameter_docs.py as a module."""
    spec = importlib.util.spec_from_file_location(
        'gen_parameter_docs', REPO / 'tools' / 'gen_parameter_docs.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generator = load_generator()


def page_rows(text: str) -> Dict[str, List[Dict[str, str]]]:
    """Return the generated tables of a page: node name -> rows (column name -> cell)."""
    tables: Dict[str, List[Dict[str, str]]] = {}
    node = None
    for line in text.split(generator.MARKER, 1)[1].splitlines():
        heading = re.match(r'## (\w+)$', line)
        if heading:
            node = heading.group(1)
            tables[node] = []
        elif line.startswith('| `'):
            cells = [cell.strip() for cell in re.split(r'(?<!\\)\|', line)[1:-1]]
            tables[node].append(dict(zip(generator.COLUMNS, cells)))
    return tables


def test_the_checked_in_page_is_up_to_date():
    """The page equals what the generator writes from today's declarations."""
    current = generator.PAGE.read_text(encoding='utf-8')
    assert generator.render(current) == current, (
        f'docs/parameters.md is stale: run `{generator.COMMAND}` and commit the page')


def test_every_parameter_a_node_declares_is_on_the_page():
    """The page's names are the catalog's (with sorting_cell's named poses), no more."""
    tables = page_rows(generator.PAGE.read_text(encoding='utf-8'))
    documented = {row['parameter'].strip('`') for rows in tables.values() for row in rows}
    declared = set(known_parameter_names(kinematics.load_geometry('sorting_cell')))
    assert documented == declared - RCLPY_PARAMETERS
    assert set(tables) == {'kinematics', 'servo_interface', 'state_publisher',
                           'trajectory_streamer'}


def test_the_rows_say_what_rclpy_declares():
    """Type, read-only and constraints of each row are those of the parameters rclpy holds."""
    tables = page_rows(generator.render(generator.PAGE.read_text(encoding='utf-8')))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        for node_name, specs in generator.node_parameters().items():
            node = Node(f'doc_probe_{node_name}', context=context, **NODE_OPTIONS)
            try:
                declare_parameters(node, specs)
                for row in tables[node_name]:
                    name = row['parameter'].strip('`')
                    kind = node.get_parameter(name).type_.name.lower()   # e.g. double_array
                    assert row['type'].split('[')[0] == kind.replace('_array', ''), row
                    assert row['type'].endswith(']') == kind.endswith('_array'), row
                    descriptor = node.describe_parameter(name)
                    assert row['read-only'] == ('yes' if descriptor.read_only else 'no'), row
                    assert row['range'] == (descriptor.additional_constraints or '-'), row
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_units_defaults_and_the_shipped_file_are_shown():
    """A scalar with a range, an array with units per element, a value of the shipped file."""
    rows = {row['parameter'].strip('`'): row
            for row in page_rows(generator.PAGE.read_text(encoding='utf-8'))[
                'trajectory_streamer']}
    assert rows['rates.feedback_hz']['unit'] == 'Hz'
    assert rows['rates.feedback_hz']['range'] == 'in [0.5, 200.0]'
    assert rows['limits.max_acceleration']['unit'] == 'm/s^2'
    assert rows['named_poses.pick']['unit'] == 'm, m, rad'
    assert rows['named_poses.pick']['default'] == '`[0.0, 0.6, 0.0]`'
    assert rows['rates.stream_hz']['ppm_driver.yaml'] == '500.0'
    assert rows['motion_config']['ppm_driver.yaml'] == '-'


def test_a_changed_declaration_makes_the_page_stale(monkeypatch, tmp_path, capsys):
    """Another default in the code: --check fails naming the command; writing fixes it."""
    page = tmp_path / 'parameters.md'
    page.write_text(generator.PAGE.read_text(encoding='utf-8'), encoding='utf-8')
    monkeypatch.setattr(generator, 'PAGE', page)
    changed = tuple(ParamSpec(spec.name, 12.5, spec.description, value_range=spec.value_range)
                    if spec.name == 'rates.markers_hz' else spec
                    for spec in state_publisher.PARAMETERS)
    monkeypatch.setattr(state_publisher, 'PARAMETERS', changed)
    assert generator.main(['--check']) == 1
    assert generator.COMMAND in capsys.readouterr().err
    assert generator.main([]) == 0
    assert generator.main(['--check']) == 0
    assert '| `rates.markers_hz` | double | Hz | `12.5` |' in page.read_text(encoding='utf-8')


def test_a_page_without_the_marker_is_refused(monkeypatch, tmp_path):
    """A page whose generated part cannot be found is not overwritten."""
    page = tmp_path / 'parameters.md'
    page.write_text('# Parameters\n\nhand-written only\n', encoding='utf-8')
    monkeypatch.setattr(generator, 'PAGE', page)
    assert generator.main([]) == 1
    assert page.read_text(encoding='utf-8') == '# Parameters\n\nhand-written only\n'
    with pytest.raises(generator.StalePageError):
        generator.render(page.read_text(encoding='utf-8'))
