"""The code's layout: the module map in docs/architecture.md, the layers' import order."""

import ast
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'uneven_planner'
# Layers in import order: a module imports only from its own layer and those before it.
LAYERS = ('errors', 'core', 'nav', 'sim', 'ros', 'experiments', 'tools', 'cli', '__main__')


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    found = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(ROOT).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        found['.'.join(parts)] = path
    return found


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules ``path`` imports, anywhere in the file."""
    targets = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:
                full = f'{node.module}.{alias.name}'
                targets.add(full if full in modules else node.module)
        elif isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
    return {t for t in targets if t in modules}


def _layer(module: str) -> int:
    """Index in LAYERS of the module's layer (the package itself before every layer)."""
    parts = module.split('.')
    return LAYERS.index(parts[1]) if len(parts) > 1 else -1


def test_every_module_is_in_the_architecture_map_and_nothing_else():
    text = (ROOT / 'docs' / 'architecture.md').read_text()
    block = text.split('## Code layout', 1)[1].split('```', 2)[1]
    listed, stack = set(), []
    for line in block.splitlines()[1:]:
        match = re.match(r'( *)(\S+)', line)
        if not match:
            continue
        depth, name = len(match.group(1)) // 2, match.group(2)
        del stack[depth:]
        if name.endswith('/'):
            stack.append(name.rstrip('/'))
        else:
            listed.add('/'.join(stack + [name]))
    actual = {str(p.relative_to(ROOT)) for p in PACKAGE.rglob('*.py') if p.name != '__init__.py'}
    assert listed == actual, {'not in the map': sorted(actual - listed),
                              'in the map, not in the package': sorted(listed - actual)}


def test_readme_layout_names_every_subpackage():
    text = (ROOT / 'README.md').read_text().split('## Layout', 1)[1].split('\n## ', 1)[0]
    subpackages = {p.parent.name for p in PACKAGE.glob('*/__init__.py')}
    assert {s for s in subpackages if f'`{s}/`' not in text} == set()


def test_layers_import_only_earlier_layers_and_nothing_imports_the_command_line():
    modules = _modules()
    upward = []
    for name, path in modules.items():
        for target in _imports(path, modules):
            if _layer(target) > _layer(name):
                upward.append(f'{name} -> {target}')
    assert upward == []
    importers = [n for n, p in modules.items() if 'uneven_planner.cli' in _imports(p, modules)]
    assert importers == ['uneven_planner.__main__']


def test_no_import_circle():
    modules = _modules()
    graph = {name: _imports(path, modules) - {name} for name, path in modules.items()}
    done, on_path = set(), []

    def visit(name: str) -> None:
        if name in on_path:
            raise AssertionError('import circle: ' + ' -> '.join(
                on_path[on_path.index(name):] + [name]))
        if name in done:
            return
        on_path.append(name)
        for target in sorted(graph[name]):
            visit(target)
        on_path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)


def test_rclpy_only_in_the_ros_shells_and_the_soak_harness():
    importers = set()
    for path in PACKAGE.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            if any(n == 'rclpy' or n.startswith('rclpy.') for n in names):
                importers.add(str(path.relative_to(PACKAGE)))
    assert {p for p in importers if not p.startswith('ros/')} <= {'tools/soak.py'}
