"""Load a user's Python controller from ``FILE.py:NAME``, the one path the command line gives.

Only the command line names a controller file (``octarm-app serve --controller``,
``octarm-app simulate --controller``): nothing a browser sends ever reaches
this module. The file is imported with `importlib` as a module of its own
(under a private name, not added to `sys.modules`), so it runs with the user's
rights like any script they start; ``NAME`` must be a callable
``NAME(t, q, qd, target) -> tau`` or an object with ``__call__`` and
``reset()`` (`octarm_app.core.user_controller`). Everything that can go wrong
(no such file, not a .py file, the import raising, no NAME, NAME not
callable, a class instead of an instance, a bad ``control_period``) raises
`ControllerFileError` naming the file and what to do.
"""

from __future__ import annotations

import importlib.util
import inspect
from pathlib import Path

from ..core.user_controller import DEFAULT_CONTROL_PERIOD, UserController

MODULE_PREFIX = "octarm_user_controller_"


class ControllerFileError(ValueError):
    """A controller file that cannot be used; the message names the file and the problem."""


def split_spec(spec: str) -> tuple[Path, str]:
    """``FILE.py:NAME`` as (path, NAME); ControllerFileError if it is not of that form."""
    path, sep, name = spec.rpartition(":")
    if not sep or not path or not name:
        raise ControllerFileError(
            f"--controller {spec!r}: expected FILE.py:NAME (e.g. pd_controller.py:tip_pd)"
        )
    if not name.isidentifier():
        raise ControllerFileError(f"--controller {spec!r}: {name!r} is not a Python name")
    return Path(path), name


def load_controller(spec: str) -> UserController:
    """The controller ``NAME`` of ``FILE.py`` (``spec`` = ``FILE.py:NAME``), checked; see the module."""
    path, name = split_spec(spec)
    if path.suffix != ".py":
        raise ControllerFileError(f"{path}: a controller file must be a .py file")
    if not path.is_file():
        raise ControllerFileError(f"{path}: no such file")
    module_spec = importlib.util.spec_from_file_location(MODULE_PREFIX + path.stem, path)
    if module_spec is None or module_spec.loader is None:
        raise ControllerFileError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(module_spec)
    try:
        module_spec.loader.exec_module(module)
    except Exception as exc:  # the user's code: any exception is theirs to fix
        raise ControllerFileError(f"{path}: importing it raised {type(exc).__name__}: {exc}") from None
    if not hasattr(module, name):
        found = sorted(k for k, v in vars(module).items() if callable(v) and not k.startswith("_"))
        raise ControllerFileError(
            f"{path}: has no {name!r} (callables defined there: {', '.join(found) or 'none'})"
        )
    obj = getattr(module, name)
    if inspect.isclass(obj):
        raise ControllerFileError(
            f"{path}:{name} is a class; make an instance in the file "
            f"(e.g. controller = {name}()) and name that"
        )
    if not callable(obj):
        raise ControllerFileError(
            f"{path}:{name} is a {type(obj).__name__}, not callable as {name}(t, q, qd, target)"
        )
    reset = getattr(obj, "reset", None)
    if reset is not None and not callable(reset):
        raise ControllerFileError(f"{path}:{name}.reset is not callable")
    period = getattr(obj, "control_period", DEFAULT_CONTROL_PERIOD)
    try:
        return UserController(obj, path.name, name, period, resets=reset is not None)
    except ValueError as exc:
        raise ControllerFileError(f"{path}: {exc}") from None
