"""Make `import whisker_slam` find the real package under pytest's importlib mode.

With --import-mode=importlib (pytest.ini) this folder's modules are named
`whisker_slam.test.<module>`, and pytest registers the workspace folder /work/main/whisker_slam
as an empty namespace package `whisker_slam`, which hides the Python package
whisker_slam/whisker_slam. Replace that placeholder by the real package (from PYTHONPATH or the
install space) before any test module imports it.
"""

import importlib
import sys

_placeholder = sys.modules.get('whisker_slam')
if _placeholder is not None and getattr(_placeholder, '__file__', None) is None:
    del sys.modules['whisker_slam']
    try:
        _real = importlib.import_module('whisker_slam')
    except ImportError:
        sys.modules['whisker_slam'] = _placeholder
    else:
        # Keep pytest's intermediate module reachable as an attribute, as pytest expects.
        _real.test = sys.modules.get('whisker_slam.test')
