"""The commands shown in the documentation's code blocks, and checks that each one is real.

A command is a line (backslash continuations joined) of a code block (fenced, or indented
by four spaces) of README.md or docs/*.md, or a part of it after ``&&``, ``||``, ``;``, ``|``
or ``&``, that starts with ``ros2``, ``ppm-`` or ``tools/dev`` (after ``NAME=value``
assignments). Usage notation is understood:
``[--flag]`` is the flag, ``<placeholder>``, ``NAME`` and ``...`` are placeholders.

The checks ask the real programs: ``ros2 <verb> [<subverb>] --help`` (ros2cli's argparse),
``ros2 pkg executables`` and ``ros2 interface list``, the package's console scripts with
``--help`` (their subcommands too), ``pytest --help`` and tools/dev.py's command table. Each
flag of a command must appear in the help of the program that takes it.
"""

import functools
import pathlib
import re
import shlex
import sys
from typing import Iterator, List, NamedTuple, Sequence, Tuple

from .packaging_helpers import dev_tool, REPO, ros_environment, ROS2, run, VENV_BIN

DOCUMENTS = (REPO / 'README.md',) + tuple(sorted((REPO / 'docs').glob('*.md')))
OPERATORS = ('&&', '||', ';', '|', '&')
ASSIGNMENT = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*=')
PLACEHOLDER = re.compile(r'<[^<>\s][^<>]*>')
INTERFACE_TYPE = re.compile(r'^[a-z][a-z0-9_]*/(msg|srv|action)/[A-Z][A-Za-z0-9]*$')
NEGATIVE_NUMBER = re.compile(r'^-\d|^-\.\d')
#: The ROS arguments rcl takes after ``--ros-args`` (rcl/arguments.h), flags only.
ROS_ARGUMENT_FLAGS = {
    '-r', '--remap', '-p', '--param', '--params-file', '-e', '--enclave', '--log-level',
    '--log-config-file', '--log-file-name', '--enable-rosout-logs', '--disable-rosout-logs',
    '--enable-stdout-logs', '--disable-stdout-logs', '--enable-external-lib-logs',
    '--disable-external-lib-logs', '--'}


class Command(NamedTuple):
    """One documented command: its words (shell-split) and where it is shown."""

    words: Sequence[str]
    where: str

    def __str__(self) -> str:
        """Return the command and its place, for messages."""
        return f'{self.where}: {shlex.join(self.words)}'


def code_block_lines(text: str) -> Iterator[Tuple[int, str]]:
    """Yield (line number, line) of the code blocks of a Markdown text, continuations joined.

    Fenced blocks (```` ``` ```` or ``~~~``) and indented ones (four spaces after a blank line).
    """
    fence, pending, start, previous_blank, indented = None, '', 0, True, False
    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if fence is None:
            if stripped.startswith(('```', '~~~')):
                fence = stripped[:3]
                continue
            indented = bool(stripped) and line.startswith(('    ', '\t')) and (
                previous_blank or indented)
            previous_blank = not stripped
            if not indented:
                continue
        elif stripped.startswith(fence):
            fence = None
            continue
        if not pending:
            start = number
        if stripped.endswith('\\'):
            pending += stripped[:-1].rstrip() + ' '
            continue
        yield start, pending + stripped
        pending = ''


def split_commands(line: str) -> List[List[str]]:
    """Return the commands of one shell line, as words (comments and operators removed)."""
    lexer = shlex.shlex(PLACEHOLDER.sub('PLACEHOLDER', line), posix=True,
                        punctuation_chars='&|;')
    lexer.whitespace_split = True
    lexer.commenters = '#'
    commands, words = [], []
    for token in lexer:
        if token in OPERATORS:
            commands.append(words)
            words = []
        else:
            words.append(token)
    commands.append(words)
    return [words for words in commands if words]


def usage_words(words: Sequence[str]) -> List[str]:
    """Return the words with usage notation removed: ``[--all]`` -> ``--all``, ``...`` gone."""
    result = []
    for word in words:
        if word.lstrip('[').startswith('-'):
            word = word.lstrip('[').rstrip(']')
        if word.strip('[]') in ('...', ''):
            continue
        result.append(word)
    return result


def documented_commands() -> List[Command]:
    """Return every ros2, ppm-* and tools/dev command of the documentation's code blocks."""
    commands = []
    for document in DOCUMENTS:
        name = document.relative_to(REPO)
        for number, line in code_block_lines(document.read_text(encoding='utf-8')):
            for words in split_commands(line):
                while words and ASSIGNMENT.match(words[0]):
                    words = words[1:]
                if words and (words[0] in ('ros2', 'tools/dev') or words[0].startswith('ppm-')):
                    commands.append(Command(tuple(usage_words(words)), f'{name}:{number}'))
    return commands


# --- the real programs --------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def help_text(*command: str) -> str:
    """Return what ``COMMAND --help`` prints; fail when it does not exit 0."""
    result = run([*command, '--help'], ros_environment(), cwd=pathlib.Path('/'))
    assert result.returncode == 0, (f'`{" ".join(command)} --help` failed '
                                    f'({result.returncode}):\n{result.stdout}\n{result.stderr}')
    return result.stdout


def listed_commands(text: str) -> List[str]:
    """Return the names of ros2cli's ``Commands:`` section of a help text."""
    section = text.split('\nCommands:\n', 1)
    if len(section) == 1:
        return []
    return re.findall(r'^  ([a-z][\w-]*)  ', section[1], re.M)


def subcommand_choices(text: str) -> List[str]:
    """Return the subcommands an argparse help text lists under ``positional arguments``."""
    if '\npositional arguments:\n' not in text:
        return []
    positional = text.split('\npositional arguments:\n', 1)[1].split('\n\n')[0]
    choices = re.search(r'^  \{([\w,-]+)\}', positional, re.M)
    if choices:
        return choices.group(1).split(',')
    return re.findall(r'^    ([a-z][\w-]*)(?:\s|$)', positional, re.M)


def node_scripts() -> List[str]:
    """Return the console scripts that are single nodes (setup.py: ppm_driver.nodes.*_node).

    They take ROS arguments only (and ``--help``, which prints their usage).
    """
    text = (REPO / 'setup.py').read_text(encoding='utf-8')
    return re.findall(r"'([\w-]+) = ppm_driver\.nodes\.\w+_node:main'", text)


@functools.lru_cache(maxsize=None)
def package_executables() -> List[str]:
    """Return what ``ros2 pkg executables ppm_driver`` lists."""
    result = run([ROS2, 'pkg', 'executables', 'ppm_driver'], ros_environment())
    assert result.returncode == 0, result.stderr
    return [line.split()[1] for line in result.stdout.splitlines() if line.strip()]


@functools.lru_cache(maxsize=None)
def interface_types() -> List[str]:
    """Return every interface type ``ros2 interface list`` knows."""
    result = run([ROS2, 'interface', 'list'], ros_environment())
    assert result.returncode == 0, result.stderr
    return [line.strip() for line in result.stdout.splitlines() if '/' in line]


def check_flags(words: Sequence[str], text: str, program: str, command: Command) -> None:
    """Require every flag of ``words`` (up to ``--ros-args``) to appear in a help ``text``."""
    for index, word in enumerate(words):
        if word == '--ros-args':
            check_ros_arguments(words[index + 1:], command)
            return
        if word.startswith('-') and not NEGATIVE_NUMBER.match(word):
            flag = word.split('=', 1)[0]
            assert re.search(rf'(?<![\w-]){re.escape(flag)}(?![\w-])', text), (
                f'{command}\n  `{program}` has no flag {flag}')


def check_ros_arguments(words: Sequence[str], command: Command) -> None:
    """Require the flags after ``--ros-args`` to be ROS arguments."""
    for word in words:
        if word.startswith('-') and not NEGATIVE_NUMBER.match(word):
            assert word in ROS_ARGUMENT_FLAGS, f'{command}\n  {word} is not a ROS argument'


def check_console_script(words: Sequence[str], command: Command) -> None:
    """Check ``SCRIPT [SUBCOMMAND] ARGS`` against the package's console script's help."""
    script, args = words[0], list(words[1:])
    scripts = dev_tool().console_scripts()
    assert script in scripts, f'{command}\n  {script} is none of setup.py\'s {scripts}'
    if script in node_scripts():
        check_flags(args, '', f'{script} (a node: ROS arguments only)', command)
        return
    if '--ros-args' in args:
        check_ros_arguments(args[args.index('--ros-args') + 1:], command)
        args = args[:args.index('--ros-args')]
    program = [str(VENV_BIN / script)]
    text = help_text(*program)
    for word in args:        # options of a level, its subcommand, that one's options, ...
        if word in subcommand_choices(text):
            program.append(word)
            text = help_text(*program)
        else:
            check_flags([word], text, ' '.join([script, *program[1:]]), command)


def check_ros2(words: Sequence[str], command: Command) -> None:
    """Check ``ros2 VERB [SUBVERB] ARGS`` against ros2cli (and ``ros2 run``'s executable)."""
    verbs = listed_commands(help_text(str(ROS2)))
    assert len(words) > 1 and words[1] in verbs, f'{command}\n  ros2 has the verbs {verbs}'
    program, args = [str(ROS2), words[1]], list(words[2:])
    text = help_text(*program)
    subverbs = listed_commands(text)
    if subverbs:
        assert args and args[0] in subverbs, (
            f'{command}\n  ros2 {words[1]} has the verbs {subverbs}')
        program.append(args.pop(0))
        text = help_text(*program)
    for word in args:
        if INTERFACE_TYPE.match(word):
            assert word in interface_types(), f'{command}\n  no interface {word}'
    if words[1] != 'run':
        check_flags(args, text, ' '.join(['ros2', *program[1:]]), command)
        return
    positional = [index for index, word in enumerate(args) if not word.startswith('-')]
    assert len(positional) >= 2, f'{command}\n  ros2 run needs a package and an executable'
    package, executable = args[positional[0]], args[positional[1]]
    check_flags(args[:positional[0]], text, 'ros2 run', command)
    assert package == 'ppm_driver', f'{command}\n  not a package of this repository'
    if executable == 'PLACEHOLDER':
        return
    assert executable in package_executables(), (
        f'{command}\n  ros2 pkg executables ppm_driver lists {package_executables()}')
    check_console_script([executable, *args[positional[1] + 1:]], command)


def check_tools_dev(words: Sequence[str], command: Command) -> None:
    """Check ``tools/dev COMMAND ARGS`` against tools/dev.py (and what it hands ARGS to)."""
    dev = dev_tool()
    names = ['setup', *dev.COMMANDS]
    assert len(words) > 1 and words[1] in names, f'{command}\n  tools/dev has {names}'
    args = list(words[2:])
    if words[1] == 'setup':
        assert not args, f'{command}\n  tools/dev setup takes no arguments'
    elif words[1] == 'run':
        script, default_args = dev.RUN_TARGET
        check_console_script([script, *default_args, *args], command)
    elif words[1] == 'test':
        check_flags(args, help_text(sys.executable, '-m', 'pytest'), 'pytest', command)
        for word in args:
            if not word.startswith('-') and ('/' in word or word.endswith('.py')):
                assert (REPO / word.split('::')[0]).exists(), f'{command}\n  no {word}'
    elif args:
        check(Command(tuple(args), command.where))


def check(command: Command) -> None:
    """Check one documented command; AssertionError naming what does not exist."""
    words = command.words
    if words[0] == 'ros2':
        check_ros2(words, command)
    elif words[0] == 'tools/dev':
        check_tools_dev(words, command)
    elif words[0].startswith('ppm-'):
        check_console_script(words, command)
