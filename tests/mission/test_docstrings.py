"""Every public function, class and method of the four packages has a docstring.

Modules are found with :mod:`pkgutil` (new modules are covered automatically); names starting
with ``_`` and objects imported from elsewhere are skipped. ``__main__`` modules are not
imported (they run the CLI).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

PACKAGES = ("mission", "planner", "autopilot_bridge", "sim")


def modules() -> list[str]:
    out = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        out.append(name)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{name}."):
            if info.name.rsplit(".", 1)[-1] != "__main__":
                out.append(info.name)
    return sorted(out)


def undocumented(modname: str) -> list[str]:
    mod = importlib.import_module(modname)
    missing = []
    if not inspect.getdoc(mod):
        missing.append(f"{modname} (module)")
    for name, obj in vars(mod).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isfunction(obj):
            if not obj.__doc__:
                missing.append(f"{modname}.{name}")
        elif inspect.isclass(obj):
            if not obj.__doc__:
                missing.append(f"{modname}.{name} (class)")
            for mname, member in vars(obj).items():
                if mname.startswith("_"):
                    continue
                func = member.__func__ if isinstance(member, classmethod | staticmethod) else member
                if isinstance(func, property):
                    func = func.fget
                if inspect.isfunction(func) and not inspect.getdoc(func):
                    missing.append(f"{modname}.{name}.{mname}")
    return missing


def test_modules_found():
    found = modules()
    assert "mission.schema" in found and "planner.core.envelope" in found


@pytest.mark.parametrize("modname", modules())
def test_public_api_documented(modname):
    assert undocumented(modname) == []
