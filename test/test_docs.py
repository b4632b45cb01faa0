"""The manual agrees with the code: parameters documented, links alive, nothing outside."""

import importlib
import importlib.util
import os
import re
import subprocess
import sys

from navkf_ros.nodes.parameters import ParamSpec
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(REPO, 'doc')
NODES = ['motor_bridge', 'gyro_driver', 'ekf_node', 'quadratic_controller', 'fake_hardware']
# module attributes (lists) and functions (returning lists) that hold a node's ParamSpecs
SPEC_CALLABLES = ('parameter_specs', 'specs', 'param_specs')

# [text](target) in Markdown, not an image's or a code span's look-alike
LINK = re.compile(r'(?<!\\)\[[^\]\n]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
# the path of the protocol files the package was written from, outside the repository
OUTSIDE = ('/' + 'shared' + '/', 'shared' + '/specs')


def node_specs(module):
    """
    Return every ParamSpec a node module declares, found by shape rather than by name.

    A module-level list of ParamSpec (``SPECS``, ``PARAMS``, ``RUNTIME_SPECS``, ...) or a
    module-level function named like ``parameter_specs`` that returns one.
    """
    found = {}
    for attr, value in vars(module).items():
        if callable(value) and attr in SPEC_CALLABLES:
            value = value()
        if isinstance(value, (list, tuple)) and value \
                and all(isinstance(s, ParamSpec) for s in value):
            for spec in value:
                found[spec.name] = spec
    return list(found.values())


def markdown_files():
    """Return README.md and every Markdown file under doc/, as absolute paths."""
    files = [os.path.join(REPO, 'README.md')]
    for root, _dirs, names in os.walk(DOC):
        files += [os.path.join(root, n) for n in sorted(names) if n.endswith('.md')]
    return files


def anchors(path):
    """Return the anchors GitHub makes of a Markdown file's headings."""
    with open(path, encoding='utf-8') as f:
        text = re.sub(r'```.*?```', '', f.read(), flags=re.S)
    slugs = set()
    for heading in re.findall(r'^#{1,6}\s+(.*?)\s*#*$', text, flags=re.M):
        slug = re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')
        slugs.add(slug)
    return slugs


def code_free(text):
    """Return the text with fenced code blocks and inline code spans blanked out."""
    text = re.sub(r'```.*?```', '', text, flags=re.S)
    return re.sub(r'`[^`\n]*`', '', text)


@pytest.mark.parametrize('node', NODES)
def test_every_parameter_is_on_the_node_page(node):
    """Each parameter a node declares is named (as `name`) on doc/nodes/<node>.md."""
    module = importlib.import_module(f'navkf_ros.nodes.{node}')
    specs = node_specs(module)
    assert len(specs) >= 5, f'found only {len(specs)} parameters in {module.__name__}'
    page = os.path.join(DOC, 'nodes', f'{node}.md')
    assert os.path.isfile(page), f'no page for {node}: {page}'
    with open(page, encoding='utf-8') as f:
        text = f.read()
    missing = [s.name for s in specs if f'`{s.name}`' not in text]
    assert not missing, f'{os.path.relpath(page, REPO)} does not name {missing}'


def test_the_spec_finder_finds_a_known_parameter():
    """The finder above sees the shared geometry parameters (so an empty find fails)."""
    module = importlib.import_module('navkf_ros.nodes.ekf_node')
    names = {s.name for s in node_specs(module)}
    assert {'wheel_radius', 'wheel_separation', 'mode'} <= names


def test_relative_links_point_at_files():
    """Every relative link in README.md and doc/**/*.md names an existing file and heading."""
    broken = []
    for path in markdown_files():
        with open(path, encoding='utf-8') as f:
            text = code_free(f.read())
        for target in LINK.findall(text):
            if re.match(r'[a-z][a-z0-9+.-]*:', target):
                continue  # http:, https:, mailto:
            file_part, _, anchor = target.partition('#')
            resolved = os.path.normpath(os.path.join(os.path.dirname(path), file_part)) \
                if file_part else path
            if not os.path.exists(resolved):
                broken.append(f'{os.path.relpath(path, REPO)}: {target}')
            elif anchor and resolved.endswith('.md') and anchor not in anchors(resolved):
                broken.append(f'{os.path.relpath(path, REPO)}: {target} (no such heading)')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_the_link_pattern_sees_links(tmp_path):
    """The link pattern finds a plain and an anchored link and ignores code spans."""
    text = 'see [a](x/a.md) and [b](b.md#part) but not `[c](c.md)`'
    assert LINK.findall(code_free(text)) == ['x/a.md', 'b.md#part']
    page = tmp_path / 'page.md'
    page.write_text('# A `title`: here\n\n## The spin test (once, for it)\n')
    assert anchors(str(page)) == {'a-title-here', 'the-spin-test-once-for-it'}


def test_nothing_points_outside_the_repository():
    """No tracked file mentions the protocol files' location outside the repository."""
    try:
        out = subprocess.run(['git', 'ls-files', '-z'], cwd=REPO, capture_output=True,
                             check=True, timeout=30).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f'not a git checkout: {exc}')
    offenders = []
    for name in out.decode().split('\0'):
        path = os.path.join(REPO, name)
        if not name or not os.path.isfile(path):
            continue
        with open(path, 'rb') as f:
            data = f.read()
        if b'\0' in data:
            continue  # binary
        text = data.decode('utf-8', errors='replace')
        for number, line in enumerate(text.splitlines(), 1):
            if any(needle in line for needle in OUTSIDE):
                offenders.append(f'{name}:{number}: {line.strip()}')
    assert not offenders, 'points outside the repository:\n' + '\n'.join(offenders)


def test_the_module_table_of_development_md_is_current():
    """doc/development.md's module table is what the docstrings say (regenerate: --write)."""
    script = os.path.join(REPO, 'scripts', 'module_table.py')
    result = subprocess.run([sys.executable, script, '--check'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_the_module_table_check_fails_when_a_docstring_changes(tmp_path):
    """A tree whose docstrings differ from the table is reported stale."""
    spec = importlib.util.spec_from_file_location(
        'module_table', os.path.join(REPO, 'scripts', 'module_table.py'))
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    tree = tmp_path / 'navkf_ros' / 'core'
    tree.mkdir(parents=True)
    (tree / 'thing.py').write_text('"""\nA thing that does one job.\n\nMore.\n"""\n')
    assert '| `core.thing` | A thing that does one job. |' in table.table(str(tmp_path))
    assert table.table(str(tmp_path)) != table.current_doc()[1]
