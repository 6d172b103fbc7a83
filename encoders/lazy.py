"""A package's names imported on first use (PEP 562): importing one light module of the package, or the
package itself, loads none of the heavy ones (torch)."""

import importlib


def lazy_exports(package: str, exports: dict[str, str]):
    """``(__getattr__, __all__)`` for the package ``package`` whose public names live in the modules
    ``exports`` maps them to."""

    def __getattr__(name: str):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(exports[name]), name)

    return __getattr__, sorted(exports)
