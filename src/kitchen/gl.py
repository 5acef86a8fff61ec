"""Headless OpenGL selection for MuJoCo.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so this module must
run before that import; ``src.kitchen`` imports it first for that reason.
"""

from __future__ import annotations

import gc
import os
import sys

from src.utils.errors import ProjectError

GL_INSTALL_HINT = (
    "MuJoCo could not create an OpenGL context for offscreen rendering ({cause}). On "
    "Debian/Ubuntu install Mesa's EGL (`apt-get install libegl1 libegl-mesa0 "
    "libgl1-mesa-dri`) and use MUJOCO_GL=egl (GPU or llvmpipe), or install OSMesa "
    "(`apt-get install libosmesa6`) and use MUJOCO_GL=osmesa (software); with a display, "
    "MUJOCO_GL=glfw. MUJOCO_GL is currently {value!r}."
)


class GLUnavailableError(ProjectError, RuntimeError):
    """No OpenGL backend works: the machine lacks a library the user can install. A
    :class:`ProjectError`, so the CLI prints it as an ``error:`` line, not a traceback
    (src/utils/errors.py); still a RuntimeError, for callers that catch one."""


def configure_headless_gl() -> str | None:
    """Select ``MUJOCO_GL=egl`` on a Linux machine without a display, if the user set none.

    A value the user set always wins. Returns the value in force afterwards.
    """
    if "MUJOCO_GL" not in os.environ:
        no_display = not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
        if sys.platform.startswith("linux") and no_display:
            os.environ["MUJOCO_GL"] = "egl"
            # PyOpenGL, used by gymnasium's MuJoCo renderer, needs the same platform.
            os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return os.environ.get("MUJOCO_GL")


def gl_error(cause: BaseException) -> GLUnavailableError:
    """The error to raise when no GL backend works, naming what to install.

    The failed attempt's traceback holds MuJoCo's half-made GL context, whose ``__del__``
    fails ("Exception ignored in GLContext.__del__", with a traceback) when it is freed;
    it is dropped here, that one complaint unheard, so the user sees the error line only."""
    text = f"{type(cause).__name__}: {cause}"
    previous = sys.unraisablehook

    def quiet_mujoco_del(unraisable) -> None:
        if not getattr(unraisable.object, "__module__", "").startswith("mujoco"):
            previous(unraisable)

    sys.unraisablehook = quiet_mujoco_del
    try:
        cause.__traceback__ = None
        gc.collect()
    finally:
        sys.unraisablehook = previous
    return GLUnavailableError(GL_INSTALL_HINT.format(cause=text, value=os.environ.get("MUJOCO_GL")))
