"""The filling of JSON messages (``results/jsonrows.py``): the compiled fill (``_jsonfill.c``) and the
Python one give the same bytes, and both refuse what does not fit."""

import json

import numpy as np
import orjson
import pytest
from compilers import c_compiler

from quadstudy.results import jsonrows
from quadstudy.results.jsonrows import TokenTable, compiled_fill, fill, python_fill, template_pieces

needs_compiled = pytest.mark.skipif(compiled_fill is None, reason="installed without the compiled fill")


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler: the package has the Python fill only")
def test_the_installation_has_the_compiled_fill():
    """``pip install`` builds it where a C compiler is found (setup.py), as the compiled step."""
    assert compiled_fill is not None, "a C compiler is found but the fill is not compiled: pip install -e ."


def both_fills(templates, index, table):
    """The messages of the Python fill, after checking that the compiled one gives the same."""
    expected = python_fill(templates, np.ascontiguousarray(index, dtype=np.int64), table)
    if compiled_fill is not None:
        assert fill(templates, index, table) == expected
    return expected


def mixed_table(rng) -> tuple[TokenTable, np.ndarray]:
    """A table of floats (extremes included), ints, booleans and strings JSON must escape, and the
    indices of all its tokens."""
    table = TokenTable()
    floats = np.concatenate((rng.normal(size=40) * 10.0 ** rng.integers(-300, 300, 40), [-0.0, 5e-324, 1e16]))
    parts = [
        table.numbers(floats.reshape(-1, 1)),
        table.texts([orjson.dumps(s) for s in ('odd, "quoted"\nline é', "a]b[c", "%s%%", "")]),
        table.numbers(rng.integers(-(2**62), 2**62, 7)),
        table.numbers(np.zeros((0, 3))),  # an empty array: no tokens
        table.numbers(rng.random(5) < 0.5),
        table.texts([b"null"]),
    ]
    return table, np.concatenate([part.reshape(-1) for part in parts])


def test_fills_agree_on_every_kind_of_token_and_template():
    rng = np.random.default_rng(3)
    table, tokens = mixed_table(rng)
    assert table.count == len(tokens) == len(table.tokens())
    templates = (b'{"a":%s,"b":%s}', b"[%s]", b'{"100%%":%s,"s":"%%s"}', b'{"none":0}', b"%s%s")
    slots = sum(len(piece) - 1 for piece in template_pieces(templates))
    index = rng.choice(tokens, size=(9, slots))
    messages = both_fills(templates, index, table)
    assert len(messages) == 9 * len(templates)
    values = table.tokens()
    for k in range(9):
        row = [values[i] for i in index[k]]
        expected = [
            b'{"a":%s,"b":%s}' % (row[0], row[1]),
            b"[%s]" % row[2],
            b'{"100%%":%s,"s":"%%s"}' % row[3],
            b'{"none":0}',
            row[4] + row[5],
        ]
        assert messages[k * len(templates) : (k + 1) * len(templates)] == expected


def test_number_tokens_read_back_exactly():
    rng = np.random.default_rng(4)
    values = np.concatenate((rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200), [0.1 + 0.2, -0.0]))
    table = TokenTable()
    index = table.numbers(values.reshape(-1, 2))
    messages = both_fills((b'{"x":%s,"y":%s}',), index, table)
    back = np.array([[m["x"], m["y"]] for m in map(json.loads, messages)])
    assert back.tobytes() == values.tobytes()  # every bit, the sign of zero too


def test_no_rows_give_no_messages():
    table = TokenTable()
    table.numbers(np.arange(3))
    assert both_fills((b"[%s]",), np.zeros((0, 1), dtype=np.int64), table) == []


@pytest.mark.parametrize(
    "templates, part, index",
    [
        ((b"[%s]",), b"[1,2]", np.zeros((2, 2), dtype=np.int64)),  # more columns than slots
        ((b"[%s]",), b"[", np.zeros((1, 1), dtype=np.int64)),  # not an array
        ((b"[%s]",), b"[1,,2]", np.zeros((1, 1), dtype=np.int64)),  # an empty token
        ((b"[%s]",), b"[", np.zeros((0, 1), dtype=np.int64)),  # refused with no rows too
    ],
)
def test_both_fills_refuse_the_same(templates, part, index):
    table = TokenTable()
    table.parts.append(part)
    with pytest.raises(ValueError):
        python_fill(templates, index, table)
    if compiled_fill is not None:
        with pytest.raises(ValueError):
            fill(templates, index, table)


def test_no_templates_give_no_messages():
    table = TokenTable()
    assert both_fills((), np.zeros((3, 0), dtype=np.int64), table) == []


@needs_compiled
def test_a_message_count_beyond_a_list_is_refused():
    """rows * templates would wrap around (an index of 2**62 rows of no slots, which numpy cannot
    make but a buffer can): refused, not written past the end of a short list."""
    import ctypes

    index = memoryview((ctypes.c_int64 * 0 * 2**62)())
    with pytest.raises(ValueError, match="too many messages"):
        compiled_fill(((b"{}",),) * 4, (), index)


@pytest.mark.parametrize("bad", [-1, 3])
def test_an_index_beyond_the_tokens_is_refused(bad):
    table = TokenTable()
    table.numbers(np.arange(3.0))
    index = np.array([[0], [bad]])
    with pytest.raises(ValueError, match="not one of the 3 tokens"):
        python_fill((b"[%s]",), index, table)
    if compiled_fill is not None:
        with pytest.raises(ValueError, match="not one of the 3 tokens"):
            fill((b"[%s]",), index, table)


@pytest.mark.parametrize("template", [b'{"a":%d}', b'{"a":%s}\n', b"100%"])
def test_a_template_that_is_not_one_is_refused(template):
    with pytest.raises(ValueError, match="template"):
        template_pieces((template,))


@needs_compiled
@pytest.mark.parametrize(
    "pieces, parts, index, error",
    [
        (((b"[", b"]"),), (b"[1,,2]",), [[0]], ValueError),  # an empty token
        (((b"[", b"]"),), (b"[1,2,]",), [[0]], ValueError),
        (((b"[", b"]"),), (b"1,2",), [[0]], ValueError),  # not an array
        (((b"[", b"]"),), (b"[",), [[0]], ValueError),
        (((b"[", b"]"),), ("[1]",), [[0]], TypeError),  # a str
        (((b"[", b"]"),), ((b"1", "2"),), [[0]], TypeError),
        (((b"[", b"]"),), (b"[1]",), [[0, 0]], ValueError),  # more columns than slots
        (((b"[", b"]"),), (b"[1]",), np.zeros((1, 1)), ValueError),  # floats
        (((b"[", b"]"),), (b"[1]",), np.zeros((2, 2), dtype=np.int64)[:, :1], ValueError),  # not contiguous
        (((),), (b"[1]",), np.zeros((1, 0), dtype=np.int64), TypeError),  # a template without pieces
        ((("[", b"]"),), (b"[1]",), [[0]], TypeError),
    ],
)
def test_the_compiled_fill_refuses_arguments_that_do_not_fit(pieces, parts, index, error):
    if isinstance(index, list):
        index = np.array(index, dtype=np.int64)
    with pytest.raises(error):
        compiled_fill(pieces, parts, index)


def test_an_empty_number_token_is_refused_in_python_too():
    table = TokenTable()
    table.parts.append(b"[1,,2]")
    with pytest.raises(ValueError, match="empty token"):
        table.tokens()


def test_the_python_fill_is_used_without_the_compiled_one(monkeypatch):
    table = TokenTable()
    index = table.numbers(np.array([[1.5], [2.0]]))
    monkeypatch.setattr(jsonrows, "compiled_fill", None)
    assert fill((b"[%s]",), index, table) == [b"[1.5]", b"[2.0]"]
