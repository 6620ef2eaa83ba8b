"""Session set-up shared by the tests."""

from dmfftc.render import prepare_gl

# MuJoCo fixes the OpenGL backend of mujoco.Renderer when it is first imported: pick one
# that renders here (egl, then osmesa; probed in a subprocess) before any test imports it.
prepare_gl()
