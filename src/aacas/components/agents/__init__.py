"""The built-in components: each module of this package holds one kind.

A module defines its kind's parameter model, numpy rule and (optionally) compiled
rule, and registers the kind with :func:`aacas.components.base.register`. Every module
here is imported when the registry is first used, so a new kind is one new module;
``aacas list-fields`` names the registered kinds.
"""

import importlib
import pkgutil

for _info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    importlib.import_module(f"{__name__}.{_info.name}")
