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
