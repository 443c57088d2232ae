"""ament_pep257 docstring check: Google convention, summary on the first line.

Package code must document every public module, class and function; tests only need
well-formed docstrings where they have one.
"""

from ament_pep257.main import main
import pytest

MISSING_DOCSTRING = 'D100,D101,D102,D103,D104,D105,D106,D107'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257_package():
    rc = main(argv=['uneven_planner', 'launch', 'setup.py', '--convention', 'google',
                    '--add-ignore', 'D105,D107'])
    assert rc == 0, 'Found docstring style errors / warnings in the package'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257_tests():
    rc = main(argv=['test', '--convention', 'google', '--add-ignore', MISSING_DOCSTRING])
    assert rc == 0, 'Found docstring style errors / warnings in the tests'
