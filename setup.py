"""Build the C core of ringplug against the installed REBOUND/REBOUNDx wheels.

The shared library is loaded with ctypes (like REBOUNDx's ``libreboundx``), so it
is an ordinary shared object placed inside the package.  It links to the very
``librebound`` and ``libreboundx`` files the two wheels ship (``-l:<file name>``),
with an ``$ORIGIN``-relative rpath, so that at run time the dynamic linker binds it
to the libraries of whichever environment it is installed in.

Neither ``rebound`` nor ``reboundx`` is imported here: REBOUNDx builds from an
sdist whose ``libreboundx`` carries absolute RUNPATHs of the environment it was
first built in, so importing it inside pip's isolated build environment (or in a
venv that reuses a cached wheel) fails.  Headers, libraries and versions are found
from the installed distributions' metadata instead.  The REBOUND version and
struct size compiled in are checked at import (``ringplug/_lib.py``).
"""

import glob
import os
import sysconfig
import tempfile
from importlib import metadata, util

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext as _build_ext


def _installed_file(dist_name: str, predicate) -> str:
    """Absolute path of the one file of an installed distribution matching ``predicate``."""
    dist = metadata.distribution(dist_name)
    matches = [f for f in (dist.files or []) if predicate(str(f).replace(os.sep, "/"))]
    if len(matches) != 1:
        raise RuntimeError(
            f"ringplug's build expected one matching file in the installed {dist_name} "
            f"{dist.version}, found {len(matches)}: {[str(m) for m in matches]}"
        )
    return os.path.abspath(str(matches[0].locate()))


def _package_dir(name: str) -> str:
    spec = util.find_spec(name)  # a top-level name: located, not imported
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError(f"ringplug's build needs the '{name}' package installed")
    return os.path.abspath(list(spec.submodule_search_locations)[0])


def _rebound_build_paths():
    """Headers, library files and versions of the installed REBOUND and REBOUNDx."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    rebound_lib = _installed_file(
        "rebound", lambda f: "/" not in f and f.startswith("librebound") and f.endswith(suffix)
    )
    rebound_h = _installed_file("rebound", lambda f: f.endswith("src/rebound.h"))
    reboundx_lib = _installed_file(
        "reboundx", lambda f: "/" not in f and f.startswith("libreboundx") and f.endswith(suffix)
    )
    reboundx_h = os.path.join(_package_dir("reboundx"), "reboundx.h")
    if not os.path.exists(reboundx_h):
        raise RuntimeError(f"ringplug's build found no reboundx.h at {reboundx_h}")
    return {
        "include_dirs": [os.path.dirname(rebound_h), os.path.dirname(reboundx_h)],
        "libraries": [rebound_lib, reboundx_lib],
        "rebound_version": metadata.version("rebound"),
        "reboundx_version": metadata.version("reboundx"),
    }


_OPENMP_TEST = """#include <omp.h>
int main(void){
    int n = 0;
#pragma omp parallel reduction(+:n)
    n += 1;
    return n > 0 && omp_get_max_threads() > 0 ? 0 : 1;
}
"""


def _openmp_flag(compiler) -> "str | None":
    """The OpenMP flag the compiler accepts (compile and link a test), or None."""
    for flag in ("-fopenmp",):
        with tempfile.TemporaryDirectory() as tmp:
            src = os.path.join(tmp, "omp_test.c")
            with open(src, "w") as fh:
                fh.write(_OPENMP_TEST)
            try:
                objs = compiler.compile([src], output_dir=tmp, extra_postargs=[flag])
                compiler.link_executable(objs, "omp_test", output_dir=tmp, extra_postargs=[flag])
            except Exception:  # CompileError, LinkError: no OpenMP with this compiler
                continue
        return flag
    print("ringplug: the C compiler has no OpenMP; building the single-threaded core")
    return None


class build_ext(_build_ext):
    def finalize_options(self):
        super().finalize_options()
        found = _rebound_build_paths()
        self.include_dirs += found["include_dirs"]
        # Where the libraries live at run time: next to the package for a regular
        # install ($ORIGIN/..); the target environment's site-packages for an
        # editable install (the package then stays in the source tree).
        target_site = sysconfig.get_path("platlib")
        for ext in self.extensions:
            for path in found["libraries"]:
                ext.library_dirs.append(os.path.dirname(path))
                ext.extra_link_args.append("-l:" + os.path.basename(path))
            ext.extra_link_args += ["-Wl,-rpath,$ORIGIN/..", "-Wl,-rpath," + target_site]
            ext.define_macros += [
                ("RP_REBOUND_VERSION", '"' + found["rebound_version"] + '"'),
                ("RP_REBOUNDX_VERSION", '"' + found["reboundx_version"] + '"'),
            ]

    def build_extensions(self):
        # OpenMP if the compiler has it (a test compile and link), else one thread:
        # RP_OPENMP tells the C code, ringplug.openmp_info() tells the user.
        # RINGPLUG_OPENMP=0 builds without it on purpose.
        wanted = os.environ.get("RINGPLUG_OPENMP", "1") != "0"
        flag = _openmp_flag(self.compiler) if wanted else None
        for ext in self.extensions:
            if flag:
                ext.extra_compile_args.append(flag)
                ext.extra_link_args.append(flag)
                ext.define_macros.append(("RP_OPENMP", "1"))
        super().build_extensions()

    def get_export_symbols(self, ext):
        return []  # a ctypes library, not a Python module: no PyInit_ symbol needed


setup(
    cmdclass={"build_ext": build_ext},
    ext_modules=[
        Extension(
            "ringplug._libringplug",
            sources=sorted(glob.glob("csrc/*.c")),
            depends=sorted(glob.glob("csrc/*.h")),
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
