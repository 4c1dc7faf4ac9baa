"""Build the C core of ringplug against the installed REBOUND/REBOUNDx wheels.

The shared library is loaded with ctypes (like REBOUNDx's ``libreboundx``), so it
is an ordinary shared object placed inside the package.  It links to the very
``librebound`` file the ``rebound`` wheel ships (``-l:<file name>``), with an rpath
to the site-packages directory, so that the dynamic linker binds it to the
library Python already loaded.  The REBOUND version and struct size it was built
against are compiled in and checked at import (``src/ringplug/_lib.py``).
"""

import glob
import os
import sysconfig

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext as _build_ext


def _installed_paths():
    import rebound
    import reboundx

    reb_site = os.path.dirname(os.path.dirname(os.path.abspath(rebound.__file__)))
    rebx_dir = os.path.dirname(os.path.abspath(reboundx.__file__))
    rebx_site = os.path.dirname(rebx_dir)
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return reb_site, rebx_dir, rebx_site, suffix, rebound.__version__, reboundx.__version__


class build_ext(_build_ext):
    def finalize_options(self):
        super().finalize_options()
        reb_site, rebx_dir, rebx_site, suffix, reb_version, rebx_version = _installed_paths()
        target_site = sysconfig.get_path("platlib")
        self.include_dirs += [os.path.join(reb_site, "src"), rebx_dir]
        for ext in self.extensions:
            ext.library_dirs += [reb_site, rebx_site]
            ext.extra_link_args += [
                "-l:librebound" + suffix,
                "-l:libreboundx" + suffix,
                # Installed wheel: ringplug/ sits next to librebound in site-packages.
                "-Wl,-rpath,$ORIGIN/..",
                "-Wl,-rpath," + target_site,
            ]
            ext.define_macros += [
                ("RP_REBOUND_VERSION", '"' + reb_version + '"'),
                ("RP_REBOUNDX_VERSION", '"' + rebx_version + '"'),
            ]

    def get_export_symbols(self, ext):
        return []  # a ctypes library, not a Python module: no PyInit_ symbol needed


setup(
    cmdclass={"build_ext": build_ext},
    ext_modules=[
        Extension(
            "ringplug._libringplug",
            sources=sorted(glob.glob("csrc/*.c")),
            include_dirs=["csrc"],
            extra_compile_args=[
                "-std=c99",
                "-O3",
                "-fno-trapping-math",
                "-fno-math-errno",
                "-Wall",
                "-Wextra",
                "-Wno-unused-parameter",
                "-D_GNU_SOURCE",
            ],
        )
    ],
)
