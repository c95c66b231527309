"""The fuzz table's entry types and the examples shared by :mod:`fuzz_table` and
:mod:`fuzz_examples` (a module of its own, so that either imports without the other)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class Fuzz:
    """A valid call ``example() -> (args dict by parameter name)``; ``only``: parameters to mutate."""

    example: Callable[[], dict]
    only: tuple = ()
    positional: tuple = ()  # parameters passed positionally (a *args signature)
    heavy: bool = False  # a call compiles a loop (seconds): left to the slow campaign
    alias: tuple = ()  # (argument, name) pairs: the documented name a message uses for it
    nan_ok: tuple = ()  # output fields documented to hold NaN (e.g. "in flight")
    # (field, flag) pairs: +-inf in output field ``field`` is accepted only where the output's
    # boolean field ``flag`` (broadcast to it) is False, i.e. where the result itself says that
    # the value is unbounded by design; NaN, or inf where the flag is True, still fails
    flagged: tuple = ()
    # documented error classes besides ValueError (e.g. a reader's FileNotFoundError for a path
    # to no file): accepted under the same rule, a message naming the argument (or its alias)
    raises: tuple = ()


@dataclasses.dataclass(frozen=True)
class Covered:
    by: str


@dataclasses.dataclass(frozen=True)
class Pending:
    reason: str


# ----------------------------------------------------------------------------- examples

_R = np.array([[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]])
_V6 = np.array([0.1, -0.2, 0.3, 1.0, 2.0, -0.5])
_V3 = np.array([0.3, -0.2, 0.5])


def _ex(**kw):
    return lambda: kw


_MODELS = {}


def _free_ball():
    """A 2-body tree: a free base and a ball joint (nq = 11, nv = 9), built once."""
    if not _MODELS:
        import jaxkin as jk

        _MODELS["m"] = jk.Model.from_tree(
            [jk.Joint("free"), jk.Joint("ball", parent=0, origin=(0.1, 0.0, 0.3))],
            [
                jk.Body(2.0, com=(0.0, 0.0, 0.1), inertia=(0.1, 0.2, 0.3)),
                jk.Body(1.0, com=(0.0, 0.05, 0.2), inertia=(0.05, 0.05, 0.02)),
            ],
        )
    return _MODELS["m"]


_QFB = np.array([0.1, -0.2, 0.3, 0.9, 0.1, -0.3, 0.2, 0.8, 0.2, 0.1, -0.4])
_QFB = np.concatenate(
    [_QFB[:3], _QFB[3:7] / np.linalg.norm(_QFB[3:7]), _QFB[7:] / np.linalg.norm(_QFB[7:])]
)
_VFB = np.array([0.1, -0.2, 0.3, 0.5, -0.1, 0.2, 0.3, 0.1, -0.2])
_Q4 = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])


def _model_ex(**kw):
    return lambda: {"model": _free_ball(), **kw}
