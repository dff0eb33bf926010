"""model/lazy.py: a heavy library is imported when a module first uses it, not when the module is loaded."""

from __future__ import annotations

import copy
import importlib

from earthcut.model.lazy import LazyModule


def test_the_module_is_imported_on_the_first_attribute_read_and_only_once():
    imported = []

    def importer(name):
        imported.append(name)
        return importlib.import_module(name)

    lazy = LazyModule("colorsys", importer)
    assert imported == [] and "not imported yet" in repr(lazy)
    assert lazy.rgb_to_hsv(1.0, 0.0, 0.0) == (0.0, 1.0, 1.0)
    assert lazy.hsv_to_rgb(0.0, 0.0, 1.0) == (1.0, 1.0, 1.0)
    assert imported == ["colorsys"] and "(imported)" in repr(lazy)


def test_probes_of_special_names_do_not_import_it():
    imported = []
    lazy = LazyModule("colorsys", lambda name: imported.append(name) or importlib.import_module(name))
    copy.copy(lazy)  # copy, pickle and inspect look for __reduce_ex__, __wrapped__ and the like
    assert not hasattr(lazy, "__wrapped__")
    assert imported == []


def test_a_mission_check_imports_no_vision_or_registration_library():
    """The modules that name OpenCV, KISS-ICP, matplotlib and scipy.ndimage lazily load without them (run in a
    fresh interpreter: this one has them already)."""
    import json
    import subprocess
    import sys

    code = ("import sys, json\n"
            "import earthcut.plugins.inspection.mvs_two_step, earthcut.plugins.inspection.lidar_only\n"
            "import earthcut.plugins.mapping.relocalisation, earthcut.plugins.planning.planner\n"
            "import earthcut.backends.sim.camera\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('cv2', 'kiss_icp', 'matplotlib') or m.startswith('scipy.ndimage'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert json.loads(out.strip().splitlines()[-1]) == []


def test_a_package_s_lazy_exports_come_from_their_modules_when_first_read():
    """executive/tree and plugins/mapping export their names through lazy_exports (PEP 562)."""
    import json  # noqa: PLC0415
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415

    code = ("import json, sys\n"
            "import earthcut.plugins.mapping as package\n"
            "before = 'earthcut.plugins.mapping.base' in sys.modules\n"
            "plugin = package.MappingPlugin\n"
            "print(json.dumps([before, plugin.__module__, 'MappingPlugin' in vars(package), "
            "'UpdateStats' in dir(package)]))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == [False, "earthcut.plugins.mapping.base", True, True]

    import earthcut.plugins.mapping as mapping  # noqa: PLC0415

    for name, module in mapping._MODULE_OF.items():
        assert getattr(mapping, name).__module__ == f"earthcut.plugins.mapping.{module}"
    assert sorted(mapping._MODULE_OF) == sorted(mapping.__all__)
    try:
        mapping.no_such_name  # noqa: B018
    except AttributeError as missing:
        assert "earthcut.plugins.mapping" in str(missing)
    else:
        raise AssertionError("an unknown name must raise AttributeError")
