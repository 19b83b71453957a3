"""The front-end memo (dem/frontend_cache.py) hands Taichi exactly what Taichi would have
built itself: every source-position message of a whole engine's compile is compared with
Taichi's own, and a compile error in a ``ti.func`` inlined twice still names its line."""
import inspect

import pytest
import taichi as ti
from taichi.lang import kernel_impl
from taichi.lang.ast import ast_transformer_utils

from dem import SceneBuilder, Settings, Simulation, frontend_cache
from helpers import hertz


def _compile_an_engine():
    """Build and run a small scene: a new engine transforms all of its kernels."""
    b = SceneBuilder()
    b.add_material(hertz("m", 1e8, 0.3, 2500.0, mu=0.4, e=0.5, mur=0.05))
    for k in range(3):
        b.add_ball(0.002, [0.0, 0.0, 0.003 + 0.0041 * k], [0, 0, -0.1], material="m")
    b.add_plane([0, 0, 0], [0, 0, 1], material="m")
    b.add_cylinder([0, 0, 0], [0, 0, 1], 0.01, material="m")
    sim = Simulation(b.finalize(), Settings(gravity=(0, 0, -9.81), local_damping=0.1))
    sim.run(steps=20)


def test_the_memo_is_installed_on_this_taichi():
    assert frontend_cache.supported() and frontend_cache.install()
    assert hasattr(ast_transformer_utils.ASTTransformerContext.get_pos_info, "messages")


def test_every_position_message_of_an_engine_compile_is_taichis_own():
    memo = ast_transformer_utils.ASTTransformerContext.get_pos_info
    seen, wrong = [0], []

    def checked(ctx, node):
        got = memo(ctx, node)
        seen[0] += 1
        if got != memo.original(ctx, node):
            wrong.append((ctx.file, node.lineno, type(node).__name__))
        return got

    ast_transformer_utils.ASTTransformerContext.get_pos_info = checked
    try:
        _compile_an_engine()
    finally:
        ast_transformer_utils.ASTTransformerContext.get_pos_info = memo
    # a new engine compiles (transforms) all of its kernels again, inlining each ti.func at
    # every call: thousands of messages, every one of them identical to Taichi's
    assert seen[0] > 1000
    assert wrong == []
    assert len(memo.messages) < seen[0]          # positions repeat: the memo is used


def test_a_function_source_is_read_once_and_handed_out_as_a_fresh_list():
    def f(x):
        return x + 1

    a, start = kernel_impl.getsourcelines(f)
    a.append("changed by the caller")
    b, start2 = kernel_impl.getsourcelines(f)
    assert b == inspect.getsourcelines(f)[0] and start2 == start == inspect.getsourcelines(f)[1]
    assert kernel_impl.getsourcefile(f) == inspect.getsourcefile(f)


def test_the_refilled_and_dedented_sources_are_textwraps_own():
    """Every function source read so far (an engine compiled here, and whatever this test
    worker compiled before) re-filled and dedented through the memo, against textwrap itself."""
    import textwrap
    _compile_an_engine()
    memo = kernel_impl.textwrap
    assert isinstance(memo, frontend_cache.MemoTextwrap)
    assert memo.fill.cache_info().hits > memo.fill.cache_info().misses   # lines repeat at each inline
    sources = kernel_impl.getsourcelines.sources
    assert len(sources) > 50
    for src, _ in sources.values():
        filled = [memo.fill(line, tabsize=4, width=9999) for line in src]
        assert filled == [textwrap.fill(line, tabsize=4, width=9999) for line in src]
        assert memo.dedent("\n".join(filled)) == textwrap.dedent("\n".join(filled))


@ti.func
def _bad_helper(x):
    return x + _no_such_name    # noqa: F821 - the compile error under test


def test_a_compile_error_still_names_its_line_and_source():
    line = inspect.getsourcelines(_bad_helper)[1] + 2

    @ti.kernel
    def uses_it_twice() -> ti.f64:
        return _bad_helper(1.0) + _bad_helper(2.0)

    for _ in range(2):                           # the second time from the memo
        with pytest.raises(ti.TaichiNameError) as err:
            uses_it_twice()
        text = str(err.value)
        assert f'line {line}, in _bad_helper' in text and "_no_such_name" in text


def test_the_environment_switch_leaves_taichi_as_it_is():
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    probe = ("import dem.runtime\nfrom taichi.lang.ast import ast_transformer_utils as u\n"
             "print(hasattr(u.ASTTransformerContext.get_pos_info, 'messages'))")
    for value, active in (("0", "False"), ("1", "True")):
        out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=root,
                             env=dict(os.environ, MASTIC_FRONTEND_CACHE=value, PYTHONPATH=root))
        assert out.stdout.split()[-1:] == [active], out.stderr[-500:]
