"""Former place of the Structured Text interpreter, which is test support and lives in
``tests/export/st_interpreter.py``: this module re-exports it for the tests that still import
it from here (in a source checkout only; an installed rdht has no interpreter)."""

import pathlib
import sys

_TESTS_EXPORT = pathlib.Path(__file__).resolve().parents[3] / "tests" / "export"
if str(_TESTS_EXPORT) not in sys.path:
    sys.path.append(str(_TESTS_EXPORT))

from st_interpreter import (  # noqa: E402  (the test folder is on the path only from here on)
    InterpretedController,
    STError,
    STFloatingPointError,
    STFunctionBlock,
    tokenize,
)

__all__ = ["InterpretedController", "STError", "STFloatingPointError", "STFunctionBlock", "tokenize"]
