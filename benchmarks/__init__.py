"""Benchmarks of taichi-rail against the peers a user would write.

Not part of the installed package: run them in the root of a source checkout as their own
module, ``python -m benchmarks peers|wagon|mesh|packs|simd|summarise|all [options]``
(:mod:`benchmarks.__main__`); ``taichi-rail bench`` runs ``python -m benchmarks peers``.
See ``benchmarks/README.md``.
"""
