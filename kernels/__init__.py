"""Warp kernels and ``@wp.func`` helpers of softhand, one module per physical term or numerical piece.

Kernels take arrays, never softhand objects, and nothing here imports ``softhand``; the ``softhand``
package launches them (DESIGN.md, "Layout").
"""
