"""Make `import whisker_driver` find the real package under pytest's importlib mode.

With --import-mode=importlib (pytest.ini) this folder's modules are named
`whisker_driver.test.<module>`, and pytest registers the workspace folder /work/main/whisker_driver
as an empty namespace package `whisker_driver`, which hides the Python package
whisker_driver/whisker_driver. Replace that placeholder by the real package (from PYTHONPATH or the
install space) before any test module imports it.
"""

import importlib
import sys

_placeholder = sys.modules.get('whisker_driver')
if _placeholder is not None and getattr(_placeholder, '__file__', None) is None:
    del sys.modules['whisker_driver']
    try:
        _real = importlib.import_module('whisker_driver')
    except ImportError:
        sys.modules['whisker_driver'] = _placeholder
    else:
        # Keep pytest's intermediate module reachable as an attribute, as pytest expects.
        _real.test = sys.modules.get('whisker_driver.test')
