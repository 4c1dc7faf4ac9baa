"""Make the tests import the installed ringplug, with its compiled library.

``python -m pytest`` from the repository root puts the root on ``sys.path``, where
the bare ``ringplug/`` source tree lies.  After a regular (non-editable) install that
tree holds no compiled ``_libringplug``, so it is taken off the path and the installed
package is used; after an editable install (library built in place) it is the
package.  ringplug is imported here, before any test module imports ``reboundx``:
ringplug's library makes ``libreboundx`` loadable wherever the venv lives.
"""

import glob
import os
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_SOURCE_PACKAGE = os.path.join(_ROOT, "ringplug")

if not glob.glob(os.path.join(_SOURCE_PACKAGE, "_libringplug*.so")):
    sys.path[:] = [
        p for p in sys.path if os.path.abspath(p or os.curdir) != _ROOT
    ]

import ringplug  # noqa: E402,F401

