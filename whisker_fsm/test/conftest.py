"""Make `import whisker_fsm` find the real package under pytest's importlib mode.

With --import-mode=importlib (pytest.ini) this folder's modules are named
`whisker_fsm.test.<module>`, and pytest registers the workspace folder /work/main/whisker_fsm
as an empty namespace package `whisker_fsm`, which hides the Python package
whisker_fsm/whisker_fsm. Replace that placeholder by the real package (from PYTHONPATH or the
install space) before any test module imports it, and put this folder on sys.path for the
shared helper module fsm_toy_world.
"""

import importlib
from pathlib import Path
import sys

for _name in ('whisker_fsm', 'create_base'):
    _placeholder = sys.modules.get(_name)
    if _placeholder is not None and getattr(_placeholder, '__file__', None) is None:
        del sys.modules[_name]
        try:
            _real = importlib.import_module(_name)
        except ImportError:
            sys.modules[_name] = _placeholder
        else:
            # Keep pytest's intermediate module reachable as an attribute, as pytest expects.
            _real.test = sys.modules.get(_name + '.test')

_here = str(Path(__file__).resolve().parent)
if _here not in sys.path:
    sys.path.insert(0, _here)
