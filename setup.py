"""Builds the passive-force callback as a shared library loaded through ctypes.

It is compiled against the headers shipped in the mujoco wheel that pip installs for the build (the
version pinned in pyproject.toml) and linked to that wheel's libmujoco for mj_jacSite.
"""

import glob
import importlib.util
import os

from setuptools import Extension, setup


def _mujoco_dir() -> str:
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building fullcar_mj needs the mujoco wheel (see pyproject.toml)")
    return spec.submodule_search_locations[0]


mujoco_dir = _mujoco_dir()
libs = sorted(glob.glob(os.path.join(mujoco_dir, "libmujoco.so.*")))
if not libs:
    raise RuntimeError(f"no libmujoco.so.* in {mujoco_dir}")

passive = Extension(
    "fullcar_mj.engine._passive",
    sources=["fullcar_mj/engine/csrc/passive.c"],
    include_dirs=[os.path.join(mujoco_dir, "include")],
    extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-Werror"],
    # libmujoco is already loaded by `import mujoco` when the library is opened; the soname link
    # makes the loader bind mj_jacSite to that same copy.
    extra_link_args=[f"-L{mujoco_dir}", f"-l:{os.path.basename(libs[-1])}"],
)

setup(ext_modules=[passive])
