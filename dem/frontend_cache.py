"""Cheaper start-up: memoise three pure steps of Taichi's kernel front end.

Taichi turns each kernel into IR by walking its Python AST, and inlines every ``ti.func``
by walking that function's AST again at each call site. On every visited node it formats a
source-position message (file, line and a caret line wrapped by ``textwrap``) for error
reports and debug info, and for every inlined call it reads the function's source again
through ``inspect`` and re-fills and dedents its lines through ``textwrap``. Mastic's engine
inlines its contact laws, lane helpers and wall functions hundreds of times per kernel, so a
start-up spent about half of its front-end time on the first two of these steps (39 508
position messages for 5 922 distinct source positions in a 500-ball demo scene).

These are pure functions of their inputs, so they are memoised here:
- the position message, keyed by everything it reads (file, function, line offset and
  indent, the node's type and span, the first body line of a compound statement, and the
  source lines of the span themselves);
- a function's source file and lines, keyed by the function object (a redefined function,
  as in a notebook cell run again, is a new object and is read afresh);
- the re-filled and dedented source lines of a function, keyed by the text itself.

The memoised results are the very strings Taichi would build, so kernels, their offline
cache keys and compile-error messages are unchanged (tests/test_frontend_cache.py compares
every message of a scene's compile with Taichi's own). Installed only on the Taichi version
it was written against (1.7); anywhere else Taichi runs as it is. ``MASTIC_FRONTEND_CACHE=0``
in the environment turns it off (the start-up benchmark measures both).
"""
from __future__ import annotations

import os

_installed = False


def supported() -> bool:
    """Whether this Taichi has the front-end steps in the form memoised here."""
    import taichi as ti
    try:
        from taichi.lang import kernel_impl
        from taichi.lang.ast import ast_transformer_utils
    except ImportError:                      # pragma: no cover - other Taichi layouts
        return False
    return (tuple(ti.__version__[:2]) == (1, 7)
            and callable(getattr(ast_transformer_utils.ASTTransformerContext, "get_pos_info", None))
            and callable(getattr(kernel_impl, "getsourcelines", None))
            and callable(getattr(kernel_impl, "getsourcefile", None))
            and callable(getattr(getattr(kernel_impl, "textwrap", None), "fill", None)))


def enabled() -> bool:
    """Whether the environment allows the memo (``MASTIC_FRONTEND_CACHE`` not "0")."""
    return os.environ.get("MASTIC_FRONTEND_CACHE", "1").strip() != "0"


def install() -> bool:
    """Install the memo once per process; returns whether it is active."""
    global _installed
    if _installed:
        return True
    if not (enabled() and supported()):
        return False
    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils

    context = ast_transformer_utils.ASTTransformerContext
    context.get_pos_info = _memoised_position(context.get_pos_info)
    kernel_impl.getsourcefile, kernel_impl.getsourcelines = _memoised_source(kernel_impl.getsourcefile,
                                                                             kernel_impl.getsourcelines)
    kernel_impl.textwrap = MemoTextwrap()
    _installed = True
    return True


def _memoised_position(position):
    messages: dict = {}

    def get_pos_info(ctx, node):
        first, last = node.lineno, node.end_lineno
        body = getattr(node, "body", None)
        key = (ctx.file, ctx.lineno_offset, ctx.indent, ctx.func.func.__name__, type(node).__name__,
               first, last, node.col_offset, node.end_col_offset,
               body[0].lineno if isinstance(body, list) and body else None, tuple(ctx.src[first - 1:last]))
        msg = messages.get(key)
        if msg is None:
            msg = messages[key] = position(ctx, node)
        return msg

    get_pos_info.messages = messages         # for the tests: how many distinct positions
    get_pos_info.original = position
    return get_pos_info


def _memoised_source(source_file, source_lines):
    files: dict = {}
    lines: dict = {}

    def getsourcefile(func):
        if func not in files:
            files[func] = source_file(func)
        return files[func]

    def getsourcelines(func):
        if func not in lines:
            src, start = source_lines(func)
            lines[func] = (tuple(src), start)
        src, start = lines[func]
        return list(src), start              # a fresh list: the caller rewrites its lines

    getsourcelines.sources = lines           # for the tests: the sources read
    return getsourcefile, getsourcelines


class MemoTextwrap:
    """Stands in for the ``textwrap`` module inside Taichi's kernel_impl, which re-fills every
    source line and re-dedents every function at each inlined call: ``fill`` and ``dedent``
    memoised on their arguments, everything else the module's own."""

    def __init__(self):
        import functools
        import textwrap
        self._module = textwrap
        self.fill = functools.lru_cache(maxsize=1 << 16)(textwrap.fill)
        self.dedent = functools.lru_cache(maxsize=1 << 12)(textwrap.dedent)

    def __getattr__(self, name):
        return getattr(self._module, name)
