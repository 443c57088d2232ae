"""Exported programs: loaded by a later process without tracing, never stale, jit's results."""

import json
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from uneven_planner.core import program_cache
from uneven_planner.core.program_cache import Program

# A function of the shapes the planner's programs take: optax state, a registered dataclass
# (the terrain grid), a weakly typed Python float, and a closed-over array.
TOY = textwrap.dedent("""
    import json, sys
    import jax.numpy as jnp, numpy as np, optax
    from uneven_planner.core import program_cache
    from uneven_planner.core.pose import terrain_grid
    from uneven_planner.core.terrain_fit import empty_terrain

    program_cache.configure_caches(sys.argv[1])
    optimizer, weights = optax.adam(0.1), np.array([1.0, 2.0, 3.0])

    def step(x, state, grid, scale):
        update, state = optimizer.update(scale * weights * x, state, x)
        return {'x': x + update + grid.table.mean(), 'state': state}

    program = program_cache.Program(step, 'toy', (weights,))
    x = jnp.ones(3)
    out = program(x, optimizer.init(x), terrain_grid(empty_terrain()), 2.0)
    print(json.dumps({'x': np.asarray(out['x']).tolist(), 'count': int(out['state'][0].count),
                      **program_cache.counts}))
""")


def _run_toy(cache):
    done = subprocess.run([sys.executable, '-c', TOY, str(cache)], capture_output=True,
                          text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_later_process_loads_the_program_and_gets_the_same_result(tmp_path):
    first = _run_toy(tmp_path)
    second = _run_toy(tmp_path)
    # Two programs: the toy and the terrain grid's tabulation (a Program of its own).
    assert (first['traced'], first['loaded']) == (2, 0)
    assert (second['traced'], second['loaded']) == (0, 2)  # no tracing on the second start
    assert second['x'] == first['x'] and second['count'] == first['count'] == 1
    assert len(list((tmp_path / 'programs').glob('toy-*.jaxexp'))) == 1


@pytest.fixture
def programs(tmp_path, monkeypatch):
    """Programs kept in a fresh folder for one test (JAX's compilation cache untouched)."""
    monkeypatch.setattr(program_cache, '_directory', tmp_path)
    monkeypatch.setattr(program_cache, 'counts', {'loaded': 0, 'traced': 0})
    return tmp_path


def _double(x, y):
    return {'sum': 2.0 * x + y, 'x': x}


def test_matches_jit_and_traces_once_per_signature(programs):
    program = Program(_double, 'double')
    x, y = np.arange(3.0), np.ones(3)
    out = program(x, y)
    np.testing.assert_array_equal(out['sum'], 2.0 * x + y)
    program(x + 1.0, y)  # same signature: the program in memory
    assert program_cache.counts == {'loaded': 0, 'traced': 1} and program.signatures() == 1
    program(np.arange(4.0), np.ones(4))  # new shapes: a new program
    program(jnp.arange(3, dtype=jnp.float32), jnp.ones(3, dtype=jnp.float32))  # new dtype
    assert program_cache.counts['traced'] == 3
    assert len(list(programs.glob('double-*.jaxexp'))) == 3


def test_a_changed_static_or_code_is_traced_again(programs, monkeypatch):
    Program(_double, 'double', statics=(np.ones(2),))(np.ones(3), np.ones(3))
    Program(_double, 'double', statics=(np.ones(2),))(np.ones(3), np.ones(3))
    assert program_cache.counts == {'loaded': 1, 'traced': 1}
    Program(_double, 'double', statics=(np.zeros(2),))(np.ones(3), np.ones(3))
    assert program_cache.counts == {'loaded': 1, 'traced': 2}
    assert len(list(programs.glob('double-*.jaxexp'))) == 2  # one per configuration
    monkeypatch.setattr(program_cache, '_source_digest', 'edited code')
    Program(_double, 'double', statics=(np.zeros(2),))(np.ones(3), np.ones(3))
    assert program_cache.counts == {'loaded': 1, 'traced': 3}
    assert len(list(programs.glob('double-*.jaxexp'))) == 1  # older code's entries are gone


def test_an_unreadable_entry_is_traced_again_and_says_why(programs, caplog):
    Program(_double, 'double')(np.ones(3), np.ones(3))
    (entry,) = programs.glob('double-*.jaxexp')
    entry.write_bytes(b'not a program')
    with caplog.at_level('INFO', logger=program_cache.__name__):
        out = Program(_double, 'double')(np.ones(3), np.ones(3))
    np.testing.assert_array_equal(out['sum'], 3.0 * np.ones(3))
    assert program_cache.counts == {'loaded': 0, 'traced': 2}
    assert 'could not be loaded' in caplog.text


def test_without_a_directory_it_is_plain_jit(monkeypatch, tmp_path):
    monkeypatch.setattr(program_cache, '_directory', None)
    monkeypatch.setattr(program_cache, 'counts', {'loaded': 0, 'traced': 0})
    program = Program(_double, 'double')
    out = program(np.ones(3), np.ones(3))
    np.testing.assert_array_equal(out['sum'], 3.0 * np.ones(3))
    assert program_cache.counts == {'loaded': 0, 'traced': 0} and program.signatures() == 1
    assert not list(tmp_path.iterdir())


def test_a_signature_prepared_ahead_is_traced_once_and_its_call_waits_for_it(programs):
    program = Program(_double, 'double')
    x, y = np.arange(3.0), np.ones(3)
    program.ahead(np.zeros(3), np.zeros(3))  # same signature, other values
    program.ahead(np.zeros(3), np.zeros(3))  # already under way: left alone
    out = program(x, y)
    np.testing.assert_array_equal(out['sum'], 2.0 * x + y)
    assert program_cache.counts == {'loaded': 0, 'traced': 1} and program.signatures() == 1
    assert not program._ahead
    program.ahead(x, y)  # already called: nothing to prepare
    assert not program._ahead and program_cache.counts['traced'] == 1


def test_without_a_directory_ahead_fills_jits_cache(monkeypatch):
    monkeypatch.setattr(program_cache, '_directory', None)
    program = Program(_double, 'double')
    program.ahead(np.zeros(3), np.zeros(3))
    out = program(np.ones(3), np.ones(3))
    np.testing.assert_array_equal(out['sum'], 3.0 * np.ones(3))
    assert program.signatures() == 1


def test_a_failed_ahead_is_the_calls_error(programs):
    def broken(x):
        raise ValueError('no such model')

    program = Program(broken, 'broken')
    program.ahead(np.ones(3))
    with pytest.raises(ValueError, match='no such model'):
        program(np.ones(3))


def test_a_new_program_loads_its_configurations_entries_in_the_background(programs):
    Program(_double, 'double', statics=(1,))(np.ones(3), np.ones(3))
    Program(_double, 'double', statics=(1,))(np.ones(4), np.ones(4))
    Program(_double, 'double', statics=(2,))(np.ones(3), np.ones(3))  # another configuration
    program = Program(_double, 'double', statics=(1,))
    assert len(program._pending) == 2  # both shapes of its configuration, loading already
    out = program(np.ones(4), np.ones(4))
    np.testing.assert_array_equal(out['sum'], 3.0 * np.ones(4))
    assert program_cache.counts == {'loaded': 1, 'traced': 3} and len(program._pending) == 1


def test_one_made_before_the_folder_is_set_starts_loading_when_it_is(programs, monkeypatch):
    folder = programs / 'cache'
    monkeypatch.setattr(program_cache, '_directory', folder / 'programs')
    (folder / 'programs').mkdir(parents=True)
    Program(_double, 'early')(np.ones(3), np.ones(3))  # an earlier process's entry
    monkeypatch.setattr(program_cache, '_directory', None)
    early = Program(_double, 'early')  # a module-level Program, made at import
    assert not early._pending
    monkeypatch.setattr(program_cache.jax.config, 'update', lambda *args: None)
    program_cache.configure_caches(str(folder))
    assert len(early._pending) == 1
    out = early(np.ones(3), np.ones(3))
    np.testing.assert_array_equal(out['sum'], 3.0 * np.ones(3))
    assert program_cache.counts == {'loaded': 1, 'traced': 1}


@pytest.mark.parametrize('kept', [True, False])
def test_inside_a_trace_a_program_is_its_function(programs, monkeypatch, kept):
    if not kept:  # plain jit: its compiler options would be refused on a nested jit
        monkeypatch.setattr(program_cache, '_directory', None)
    program = Program(lambda x, y: _double(x, y), 'double')  # a function jit has not seen
    out = jax.jit(lambda x: program(x, x)['sum'])(np.arange(3.0))
    np.testing.assert_array_equal(out, 3.0 * np.arange(3.0))
    assert program_cache.counts == {'loaded': 0, 'traced': 0} and program.signatures() == 0
