"""Make `import create_base` find the real package under pytest's importlib mode.

With --import-mode=importlib (pytest.ini) this folder's modules are named
`create_base.test.<module>`, and pytest registers the workspace folder /work/main/create_base
as an empty namespace package `create_base`, which hides the Python package
create_base/create_base. Replace that placeholder by the real package (from PYTHONPATH or the
install space) before any test module imports it.
"""

import importlib
import sys

_placeholder = sys.modules.get('create_base')
if _placeholder is not None and getattr(_placeholder, '__file__', None) is None:
    del sys.modules['create_base']
    try:
        _real = importlib.import_module('create_base')
    except ImportError:
        sys.modules['create_base'] = _placeholder
    else:
        # Keep pytest's intermediate module reachable as an attribute, as pytest expects.
        _real.test = sys.modules.get('create_base.test')
