"""Which headless GL backend MuJoCo should use, checked cheaply without creating a GL context.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported, so `select_backend` must run before the
first ``import mujoco`` (app/render/renderer.py does). EGL (Mesa's llvmpipe on a CPU host, the
driver on a GPU host) is the default; OSMesa is the fallback when no EGL device can be opened.
"""

from __future__ import annotations

import ctypes
import os
from functools import cache

_EGL_PLATFORM_DEVICE_EXT = 0x313F
_LIBS = {"egl": ("libEGL.so.1", "libEGL.so"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so")}


def _load(backend: str) -> ctypes.CDLL:
    """The backend's shared library, or OSError naming what is missing."""
    for name in _LIBS[backend]:
        try:
            return ctypes.CDLL(name)
        except OSError:
            continue
    raise OSError(f"{backend}: none of {', '.join(_LIBS[backend])} can be loaded")


def _check_egl() -> None:
    """Open and release an EGL display on the first device, the way mujoco.egl does."""
    egl = _load("egl")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query_ptr = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    display_ptr = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    if not query_ptr or not display_ptr:
        raise OSError("egl: the driver has no EGL_EXT_device_enumeration")
    query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                             ctypes.POINTER(ctypes.c_int))(query_ptr)
    get_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p,
                                   ctypes.c_void_p)(display_ptr)
    devices = (ctypes.c_void_p * 4)()
    count = ctypes.c_int(0)
    if not query(4, devices, ctypes.byref(count)) or count.value == 0:
        raise OSError("egl: no EGL device found")
    display = get_display(_EGL_PLATFORM_DEVICE_EXT, devices[0], None)
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    egl.eglTerminate.argtypes = [ctypes.c_void_p]
    if not display or not egl.eglInitialize(display, None, None):
        raise OSError("egl: eglInitialize failed on the first EGL device")
    # No eglTerminate: the device's display is one per process, shared with mujoco.egl, and
    # terminating it here (every /healthz) made every later GL context creation fail.


def check(backend: str) -> None:
    """Raise OSError saying why `backend` cannot render here; return when it can."""
    if backend == "egl":
        _check_egl()
    elif backend == "osmesa":
        _load("osmesa")
    elif backend not in ("glfw", "glx"):
        raise OSError(f"MUJOCO_GL={backend!r}: expected egl, osmesa, glfw or glx")


def usable_backend() -> str:
    """``MUJOCO_GL`` if set, else egl when an EGL device opens, else osmesa when it loads."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if backend:
        return backend
    for candidate in ("egl", "osmesa"):
        try:
            check(candidate)
        except OSError:
            continue
        return candidate
    return "egl"  # nothing works: the renderer then fails with MuJoCo's own error text


@cache
def select_backend() -> str:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) before MuJoCo is imported; returns it."""
    backend = usable_backend()
    os.environ["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software")


def is_gpu(gl_renderer: str) -> bool:
    """Whether a GL_RENDERER string names a GPU driver rather than Mesa's CPU rasterisers."""
    return not any(name in gl_renderer.lower() for name in SOFTWARE_RENDERERS)


def render_status() -> str:
    """``"ok"`` when the backend MuJoCo uses (or would use) can render, else why not (/healthz)."""
    try:
        check(usable_backend())
    except OSError as error:
        return str(error)
    return "ok"
