"""Warp kernels and ``@wp.func`` helpers of softhand, one module per physical term or numerical piece.

Kernels take arrays, never softhand objects, and nothing here imports ``softhand``; the ``softhand``
package launches them (docs/architecture.md).
"""

MODULE_OPTIONS = {"enable_backward": False}
"""Warp options of every module here: nothing in softhand differentiates through a kernel, so no
adjoint code is generated. A cold first run (an empty kernel cache, the default hand's pinch)
compiled in 7.3 instead of 25.1 s on the 2-core CPU."""
