"""OpenGL face-id backend: a headless EGL (or OSMesa) context of our own and a raw, single-sample
framebuffer.

pyrender's own renderer always draws into a 4× multisampled framebuffer and resolves it, which blends
the colours of neighbouring faces on every edge pixel — a face id read back from it is wrong on edges
(a probe saw 29 % wrong ids at 512²). So the draw is our own: one indexed triangle list, a fragment
shader that writes ``gl_PrimitiveID`` into a 32-bit integer colour buffer, a 32-bit float depth
buffer, no multisampling, no face culling (open meshes show their inside). The EGL context is made
the way pyrender's ``EGLPlatform`` makes it, without importing pyrender (2 s of trimesh and scipy).

The context, program and buffers are created once per backend and reused across frames: the index
buffer is re-uploaded only when the topology changes, the vertex buffer only when the vertices do
(a rigidly moving frame uploads its rest pose once and then only changes the model matrix).
"""

from __future__ import annotations

import logging
import os
import sys
import threading

import numpy as np

from ..errors import LineStyleError

__all__ = ["GLBackend", "GLUnavailable", "gl_platform"]

log = logging.getLogger(__name__)

_VERTEX_SHADER = """
#version 410 core
layout(location = 0) in vec3 position;
uniform mat4 mvp;
void main() { gl_Position = mvp * vec4(position, 1.0); }
"""

_FRAGMENT_SHADER = """
#version 410 core
layout(location = 0) out int face_id;
void main() { face_id = gl_PrimitiveID; }
"""


class GLUnavailable(LineStyleError):
    """No usable OpenGL context (no EGL/OSMesa, no driver, or a failed shader)."""


# The process that first made a GL context. Mesa's driver state does not survive fork (a forked
# child that touches EGL hangs), so a forked child refuses GL and "auto" falls back to embree.
_GL_PROCESS: int | None = None


def _check_process() -> None:
    if _GL_PROCESS is not None and _GL_PROCESS != os.getpid():
        raise GLUnavailable(
            "OpenGL was initialised in a parent process before fork; start workers with the "
            "'spawn' method, or use renderer embree"
        )


def gl_platform() -> str:
    """The PyOpenGL platform the face-id context uses: ``"egl"``, ``"osmesa"`` or another name.

    PyOpenGL fixes its platform when ``OpenGL.platform`` is first imported. If the host process
    has not imported it (nor set ``PYOPENGL_PLATFORM``), the SDK imports it with EGL chosen — the
    same on every host, whether or not ``DISPLAY`` is set — and restores the environment at once,
    so nothing process-wide is left changed. If the host chose first (a DCC with its own GL, or
    ``PYOPENGL_PLATFORM=osmesa``), its choice is kept and reported.
    """
    if "OpenGL.platform" not in sys.modules:
        chosen = os.environ.get("PYOPENGL_PLATFORM")
        if chosen is None and sys.platform != "darwin":
            os.environ["PYOPENGL_PLATFORM"] = "egl"
            try:
                import OpenGL.platform  # noqa: F401
            finally:
                os.environ.pop("PYOPENGL_PLATFORM", None)
    import OpenGL.platform

    name = type(OpenGL.platform.PLATFORM).__name__.lower()
    if "linux" in name:  # PyOpenGL ≥ 4: one Linux platform that drives GLX or EGL at run time
        return "egl"
    for known in ("egl", "osmesa", "glx", "darwin", "win32", "wgl"):
        if known in name:
            return known
    return name


def _make_platform(width: int, height: int):
    global _GL_PROCESS
    _check_process()
    try:
        platform_name = gl_platform()
        if platform_name == "osmesa":
            platform = _OSMesaContext(width, height)
        elif platform_name == "egl":
            platform = _EGLContext()
        else:
            raise GLUnavailable(
                f"PyOpenGL platform is {platform_name!r} (chosen before linestyle made its "
                "context); the face-id renderer needs PYOPENGL_PLATFORM=egl or osmesa set before "
                "OpenGL is first imported"
            )
        platform.init_context()
    except GLUnavailable:
        raise
    except Exception as exc:
        raise GLUnavailable(f"no OpenGL context ({type(exc).__name__}: {exc})") from None
    _GL_PROCESS = os.getpid()
    return platform


class _EGLContext:
    """A surfaceless OpenGL 4.1 core context on the first EGL device (else the default display).

    The same steps as pyrender's ``EGLPlatform`` (whose import pulls in all of pyrender and trimesh,
    ~2 s), with two fixes for several contexts in one process: ``delete_context`` does not
    ``eglTerminate`` the display every context shares, and ``make_uncurrent`` really unbinds.
    """

    def __init__(self):
        self._display = None
        self._context = None

    def init_context(self) -> None:
        import ctypes

        import OpenGL.platform
        from OpenGL import EGL

        plugin = OpenGL.platform.PlatformPlugin.by_name("egl")
        if plugin is None:
            raise GLUnavailable("PyOpenGL has no EGL platform plugin")
        display = None
        query = EGL.eglGetProcAddress("eglQueryDevicesEXT")
        get_platform_display = EGL.eglGetProcAddress("eglGetPlatformDisplayEXT")
        if query and get_platform_display:
            from OpenGL._opaque import opaque_pointer_cls

            device_t = opaque_pointer_cls("EGLDeviceEXT")
            query_devices = ctypes.CFUNCTYPE(EGL.EGLBoolean)(query)
            query_devices.argtypes = [
                EGL.EGLint,
                ctypes.POINTER(device_t),
                ctypes.POINTER(EGL.EGLint),
            ]
            platform_display = ctypes.CFUNCTYPE(EGL.EGLDisplay)(get_platform_display)
            count = EGL.EGLint()
            devices = (device_t * 4)()
            if query_devices(4, devices, ctypes.pointer(count)) and count.value > 0:
                display = platform_display(0x313F, devices[0], None)  # EGL_PLATFORM_DEVICE_EXT
        if not display:
            display = EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)
        major, minor = EGL.EGLint(), EGL.EGLint()
        if not EGL.eglInitialize(display, ctypes.pointer(major), ctypes.pointer(minor)):
            raise GLUnavailable("eglInitialize failed")
        config_attributes = (EGL.EGLint * 5)(
            EGL.EGL_SURFACE_TYPE,
            EGL.EGL_PBUFFER_BIT,
            EGL.EGL_RENDERABLE_TYPE,
            EGL.EGL_OPENGL_BIT,
            EGL.EGL_NONE,
        )
        configs = (EGL.EGLConfig * 1)()
        n_configs = EGL.EGLint()
        if not EGL.eglChooseConfig(
            display, config_attributes, configs, 1, ctypes.pointer(n_configs)
        ):
            raise GLUnavailable("eglChooseConfig failed")
        if n_configs.value < 1:
            raise GLUnavailable("no EGL config with OpenGL support")
        if not EGL.eglBindAPI(EGL.EGL_OPENGL_API):
            raise GLUnavailable("eglBindAPI(OpenGL) failed")
        context_attributes = (EGL.EGLint * 7)(
            EGL.EGL_CONTEXT_MAJOR_VERSION,
            4,
            EGL.EGL_CONTEXT_MINOR_VERSION,
            1,
            EGL.EGL_CONTEXT_OPENGL_PROFILE_MASK,
            EGL.EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
            EGL.EGL_NONE,
        )
        context = EGL.eglCreateContext(display, configs[0], EGL.EGL_NO_CONTEXT, context_attributes)
        if not context:
            raise GLUnavailable("eglCreateContext(OpenGL 4.1 core) failed")
        self._display, self._context = display, context
        self.make_current()

    def make_current(self) -> None:
        from OpenGL import EGL

        if not EGL.eglMakeCurrent(
            self._display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, self._context
        ):
            raise GLUnavailable("eglMakeCurrent failed")

    def make_uncurrent(self) -> None:
        from OpenGL import EGL

        if self._display is not None:
            EGL.eglMakeCurrent(
                self._display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT
            )

    def delete_context(self) -> None:
        from OpenGL import EGL

        if self._display is not None and self._context is not None:
            # Unbind only our own context: a backend closed by the garbage collector (``__del__``)
            # can run in the middle of another backend's frame, whose context is the current one;
            # unbinding that made the rest of its frame draw nowhere and read back the previous
            # frame's ids (seen as a wrong depth range now and then in long processes).
            if EGL.eglGetCurrentContext() == self._context:
                self.make_uncurrent()
            EGL.eglDestroyContext(self._display, self._context)
        self._display = self._context = None


class _OSMesaContext:
    """An off-screen OSMesa OpenGL 4.1 core context (Mesa's software rasteriser), for hosts that
    set ``PYOPENGL_PLATFORM=osmesa`` (no EGL). Renders go to our own framebuffer object; the
    OSMesa colour buffer only has to exist for ``OSMesaMakeCurrent``."""

    def __init__(self, width: int, height: int):
        self.width, self.height = int(width), int(height)
        self._context = None
        self._buffer = None

    def init_context(self) -> None:
        from OpenGL import GL, arrays, osmesa

        attributes = arrays.GLintArray.asArray(
            [
                osmesa.OSMESA_FORMAT,
                GL.GL_RGBA,
                osmesa.OSMESA_DEPTH_BITS,
                24,
                osmesa.OSMESA_PROFILE,
                osmesa.OSMESA_CORE_PROFILE,
                osmesa.OSMESA_CONTEXT_MAJOR_VERSION,
                4,
                osmesa.OSMESA_CONTEXT_MINOR_VERSION,
                1,
                0,
            ]
        )
        self._context = osmesa.OSMesaCreateContextAttribs(attributes, None)
        if not self._context:
            raise GLUnavailable("OSMesaCreateContextAttribs(OpenGL 4.1 core) failed")
        self._buffer = arrays.GLubyteArray.zeros((self.height, self.width, 4))
        self.make_current()

    def make_current(self) -> None:
        from OpenGL import GL, osmesa

        if not osmesa.OSMesaMakeCurrent(
            self._context, self._buffer, GL.GL_UNSIGNED_BYTE, self.width, self.height
        ):
            raise GLUnavailable("OSMesaMakeCurrent failed")

    def make_uncurrent(self) -> None:
        pass  # OSMesa has no "release"; the next make_current rebinds

    def delete_context(self) -> None:
        from OpenGL import osmesa

        if self._context is not None:
            osmesa.OSMesaDestroyContext(self._context)
        self._context = self._buffer = None


class GLBackend:
    """Face ids per pixel with OpenGL. ``size = (width, height)``; one context per instance."""

    name = "gl"

    def __init__(self, size: tuple[int, int]):
        self.size = (int(size[0]), int(size[1]))
        self._lock = threading.Lock()
        self._platform = _make_platform(*self.size)
        try:
            self._platform.make_current()
            self._setup()
        except GLUnavailable:
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise GLUnavailable(f"OpenGL set-up failed ({type(exc).__name__}: {exc})") from None
        finally:
            self._release()
        self._topology = None
        self._vertex_key = None  # ("rigid", key) when the vertex buffer holds that rest pose
        self._vertex_count = -1
        self._model = np.eye(4)
        self._n_indices = 0

    # -- set-up -------------------------------------------------------------------------------
    def _setup(self) -> None:
        from OpenGL import GL

        self.GL = GL
        width, height = self.size
        self.renderer_name = GL.glGetString(GL.GL_RENDERER)
        self._program = self._link(
            self._compile(_VERTEX_SHADER, GL.GL_VERTEX_SHADER),
            self._compile(_FRAGMENT_SHADER, GL.GL_FRAGMENT_SHADER),
        )
        self._mvp_location = GL.glGetUniformLocation(self._program, "mvp")
        self._vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(self._vao)
        self._vbo, self._ebo = GL.glGenBuffers(2)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        GL.glEnableVertexAttribArray(0)
        GL.glVertexAttribPointer(0, 3, GL.GL_FLOAT, GL.GL_FALSE, 12, None)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self._ebo)

        self._fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        self._color_rb, self._depth_rb = GL.glGenRenderbuffers(2)
        # Single-sample storage: glRenderbufferStorage, never the Multisample variant.
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._color_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_R32I, width, height)
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._color_rb
        )
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._depth_rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT32F, width, height)
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._depth_rb
        )
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise GLUnavailable(f"integer framebuffer incomplete (status 0x{int(status):x})")
        GL.glDrawBuffers(1, [GL.GL_COLOR_ATTACHMENT0])
        GL.glDisable(GL.GL_MULTISAMPLE)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glDisable(GL.GL_BLEND)
        GL.glDisable(GL.GL_DITHER)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glViewport(0, 0, width, height)
        self._readback = np.empty((height, width), np.int32)

    def _compile(self, source: str, kind) -> int:
        GL = self.GL
        shader = GL.glCreateShader(kind)
        GL.glShaderSource(shader, source)
        GL.glCompileShader(shader)
        if not GL.glGetShaderiv(shader, GL.GL_COMPILE_STATUS):
            log = GL.glGetShaderInfoLog(shader)
            raise GLUnavailable(f"face-id shader does not compile: {log!r}")
        return shader

    def _link(self, *shaders) -> int:
        GL = self.GL
        program = GL.glCreateProgram()
        for s in shaders:
            GL.glAttachShader(program, s)
        GL.glLinkProgram(program)
        if not GL.glGetProgramiv(program, GL.GL_LINK_STATUS):
            raise GLUnavailable(
                f"face-id program does not link: {GL.glGetProgramInfoLog(program)!r}"
            )
        for s in shaders:
            GL.glDeleteShader(s)
        return program

    def _release(self) -> None:
        platform = getattr(self, "_platform", None)
        if platform is not None:
            try:
                platform.make_uncurrent()
            except Exception:  # pragma: no cover - driver specific
                pass

    # -- drawing ------------------------------------------------------------------------------
    def _upload(self, frame) -> None:
        GL = self.GL
        if frame.topology_key != self._topology or self._topology is None:
            indices = np.ascontiguousarray(frame.faces, dtype=np.uint32)
            GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self._ebo)
            GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, indices.nbytes, indices, GL.GL_STATIC_DRAW)
            self._n_indices = indices.size
            self._topology = frame.topology_key
            self._vertex_key = None
        rigid = frame.rigid
        if rigid is not None:
            key = ("rigid", rigid.key)
            if key != self._vertex_key:
                self._centre = self._write_vertices(rigid.rest_vertices)
                self._vertex_key = key
            self._model = rigid.matrix @ _translation(self._centre)
        else:
            # A deforming frame always uploads (20k vertices are 240 kB; a stale buffer is worse).
            self._centre = self._write_vertices(frame.vertices)
            self._vertex_key = None
            self._model = _translation(self._centre)

    def _write_vertices(self, vertices: np.ndarray) -> np.ndarray:
        """Upload vertices relative to their centre (float32 keeps its precision near the mesh)."""
        GL = self.GL
        vertices = np.asarray(vertices, dtype=np.float64)
        centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        data = np.ascontiguousarray(vertices - centre, dtype=np.float32)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        if len(data) == self._vertex_count:
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        else:
            GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_DYNAMIC_DRAW)
            self._vertex_count = len(data)
        return centre

    def face_ids(self, frame) -> np.ndarray:
        """(H, W) int64 index of the face seen through each pixel centre, −1 on background."""
        width, height = self.size
        if len(frame.faces) == 0:
            return np.full((height, width), -1, np.int64)
        with self._lock:
            _check_process()  # a forked child inherits handles, not a usable context
            try:
                self._platform.make_current()
            except Exception:
                # Someone terminated the EGL display (pyrender's own renderer does on delete):
                # make a fresh context once and carry on.
                self._restart()
            try:
                GL = self.GL
                GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
                GL.glViewport(0, 0, width, height)
                GL.glBindVertexArray(self._vao)
                GL.glUseProgram(self._program)
                self._upload(frame)
                camera = frame.camera
                mvp = camera.projection(self.size) @ camera.world_to_camera @ self._model
                GL.glUniformMatrix4fv(
                    self._mvp_location, 1, GL.GL_TRUE, np.ascontiguousarray(mvp, np.float32)
                )
                GL.glClearBufferiv(GL.GL_COLOR, 0, np.array([-1, 0, 0, 0], np.int32))
                GL.glClearBufferfv(GL.GL_DEPTH, 0, np.array([1.0], np.float32))
                GL.glDrawElements(GL.GL_TRIANGLES, self._n_indices, GL.GL_UNSIGNED_INT, None)
                GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
                GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 4)
                GL.glReadPixels(0, 0, width, height, GL.GL_RED_INTEGER, GL.GL_INT, self._readback)
            finally:
                self._release()
        # GL's row 0 is the bottom of the image.
        return self._readback[::-1].astype(np.int64)

    def _restart(self) -> None:
        self._platform = _make_platform(*self.size)
        self._platform.make_current()
        self._setup()
        self._topology = None
        self._vertex_key = None
        self._vertex_count = -1

    def close(self) -> None:
        platform = getattr(self, "_platform", None)
        if platform is None:
            return
        self._platform = None
        if _GL_PROCESS != os.getpid():
            return  # a forked child: the context belongs to the parent; touching EGL would hang
        try:
            platform.delete_context()
        except Exception:  # pragma: no cover - driver specific
            pass

    def __del__(self):  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass


def _translation(offset: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = offset
    return m
