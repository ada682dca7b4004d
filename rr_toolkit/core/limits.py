"""The resource limits a configuration is checked against before a run, in one place.

Each limit bounds what a configuration *implies* (cycles, waypoints, nesting, model size), so
that a run that could never finish, or would exhaust memory or the interpreter's stack, is
refused with its estimate before anything is built.  A refusal is an
:class:`~rr_toolkit.core.errors.InvalidInputError` (exit 2 from the command line) naming the
limit and the value found.

======================== ============ =====================================================
constant                 value        what it bounds
======================== ============ =====================================================
MAX_CONTROL_CYCLES       10⁹          ``duration_s / dt_s`` of a scenario (11.6 days at
                                      the chapter's 1 kHz); at least one cycle is needed.
                                      The run's log (``simulator.MAX_LOG_BYTES``, 2 GiB)
                                      refuses most long runs first: about 5 million
                                      cycles of a 6-joint arm
MAX_WAYPOINTS            10 000       points of a ``waypoints`` table or a ``csv`` file
MAX_SCENARIO_FILE_BYTES  1 MiB        size of a scenario TOML file (read before parsing;
                                      10 000 inline waypoints take about 180 KB)
MAX_TOML_DEPTH           16           nesting of tables and arrays in a scenario file (the
                                      file itself is depth 1; the built-in keys need 4)
MAX_BASE_DEPTH           32           length of a chain of ``base`` scenario files
MAX_JOINTS               100          movable joints of a robot (after ``lock_joints``)
MAX_URDF_BYTES           16 MiB       size of a URDF file (read before parsing)
MAX_PLACEMENT_M          1000 m       a joint's offset from its parent in a URDF (each
                                      coordinate; the sane range of â scales with it)
======================== ============ =====================================================

Why the joint cap: Pinocchio's ``Data`` for a model of ``nv`` joints holds four
``nv × nv × nv`` tensors of second-order derivatives (``d2tau_dqdq`` ...), 32·nv³ bytes
(32 MB at 100 joints), whatever algorithms are used; a robot keeps three such ``Data``
(plant, queries, regressor) and each controller's estimate one more.  Everything the toolkit
keeps itself is linear in the joint count.
"""

from __future__ import annotations

import re

__all__ = [
    "MAX_BASE_DEPTH",
    "MAX_CONTROL_CYCLES",
    "MAX_JOINTS",
    "MAX_PLACEMENT_M",
    "MAX_SCENARIO_FILE_BYTES",
    "MAX_TOML_DEPTH",
    "MAX_URDF_BYTES",
    "MAX_WAYPOINTS",
    "nesting_depth",
    "toml_nesting_bound",
]

#: Most control cycles (``duration_s / dt_s``) a scenario may imply.
MAX_CONTROL_CYCLES = 10**9
#: Most points of a waypoint path (inline ``points`` or rows of a waypoint CSV).
MAX_WAYPOINTS = 10_000
#: Largest scenario TOML file [bytes] (checked before it is parsed).
MAX_SCENARIO_FILE_BYTES = 1024**2
#: Deepest nesting of tables and arrays in a scenario file (the top-level table is 1).
MAX_TOML_DEPTH = 16
#: Longest chain of ``base`` scenario files (a file naming a base that names a base ...).
MAX_BASE_DEPTH = 32
#: Most movable joints of a robot model (after ``lock_joints``); see the module docstring.
MAX_JOINTS = 100
#: Largest URDF file [bytes] (checked before it is parsed).
MAX_URDF_BYTES = 16 * 1024**2
#: Largest coordinate of a URDF joint's offset from its parent [m] (a 1e308 m link would make
#: the run's sane range of the parameters infinite).
MAX_PLACEMENT_M = 1000.0


def nesting_depth(value: object, stop: int) -> int:
    """Depth of nested dicts and lists/tuples in ``value`` (a scalar is 0), counted to ``stop``.

    Iterative (no recursion, whatever the depth); returns as soon as the depth reaches
    ``stop``, so a 100 000-deep value costs no more than a ``stop``-deep one.
    """
    deepest = 0
    pending: list[tuple[object, int]] = [(value, 1)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children: list[object] = list(item.values())
        elif isinstance(item, (list, tuple)):
            children = list(item)
        else:
            continue
        deepest = max(deepest, depth)
        if deepest >= stop:
            return deepest
        pending.extend((child, depth + 1) for child in children)
    return deepest


#: What :func:`toml_nesting_bound` looks at in a key: string and comment openers, brackets,
#: dots and the characters that end a dotted key (newline, comma, equals sign) ...
_TOML_KEY_TOKEN = re.compile(r"\"\"\"|'''|[\"'#\[\]{}.\n,=]")
#: ... and in a value, where a dot (``1.5``) is no key part.
_TOML_VALUE_TOKEN = re.compile(r"\"\"\"|'''|[\"'#\[\]{}\n,=]")
#: The rest of a one-line basic string after its opening quote (escapes skipped).
_BASIC_STRING_REST = re.compile(r'(?:[^"\\\n]|\\.)*"?')


def toml_nesting_bound(text: str, stop: int) -> int:
    """Nesting depth of a TOML text, estimated before parsing (never above the parsed depth).

    Counts open brackets (inline arrays and tables, headers) and the parts of dotted keys
    (``[a.b.c]``, ``a.b.c = 1``, ``{a.b = 1}``) outside strings and comments, the top-level
    table being 1; dots in values (``1.5``) are not key parts.  Returns as soon as the
    estimate passes ``stop``.  It is the linear pre-filter the parser needs: it recurses on
    nested brackets and takes quadratic time in a dotted key's length, so a 100 000-deep text
    is refused here; :func:`nesting_depth` checks the parsed value exactly afterwards.
    """
    brackets: list[str] = []  # the open brackets, innermost last
    deepest = dots = 0
    key = True  # at a key (line start, after "{" or a "," in an inline table), not a value
    position = 0
    while deepest <= stop:
        match = (_TOML_KEY_TOKEN if key else _TOML_VALUE_TOKEN).search(text, position)
        if match is None:
            break
        token, position = match.group(), match.end()
        if token in ('"""', "'''"):
            end = text.find(token, position)
            position = len(text) if end < 0 else end + 3
        elif token == '"':
            rest = _BASIC_STRING_REST.match(text, position)
            position = position if rest is None else rest.end()
        elif token in ("'", "#"):
            end = text.find("'" if token == "'" else "\n", position)
            position = len(text) if end < 0 else end + (token == "'")
        elif token == "." and key:
            dots += 1
        elif token in "[{":
            key = token == "{" or (key and all(b == "[" for b in brackets))  # a header's [
            brackets.append(token)
            dots = 0
        elif token in "]}":
            if brackets:
                brackets.pop()
            key = False
            dots = 0
        elif token in "=\n,":
            dots = 0
            if token == "=":
                key = False
            elif token == "," or not brackets:
                key = bool(brackets) and brackets[-1] == "{" or not brackets
        deepest = max(deepest, 1 + len(brackets) + dots)
    return deepest
