"""The layout of an index entry, shared by the index (:mod:`hexmap.query.index`) and its
numpy build (:mod:`hexmap.query._numpy_build`); the kernel module keeps its own copies
(:data:`hexmap.query._kernels.ENTRY_STEPS`, ``ENTRY_CELL``), which ``tests/test_kernels.py``
checks against these.  Imports nothing.

An entry is an int64: the cell id in the low 32 bits, and above it the cell's box within
its bin, each side rounded outward to a multiple of ``1 / ENTRY_STEPS`` of the bin
(:func:`hexmap.query._kernels.entry_codes`).
"""

#: Steps per bin side of an entry's box.
ENTRY_STEPS = 16
#: The cell id in an entry's low bits.
ENTRY_CELL = (1 << 32) - 1
#: The code of a box that holds its whole bin (low sides 0, high sides 15): the entries of
#: a hashed level whose keys wrap around int64, which cannot be decoded into bins.
ENTRY_WHOLE = ((ENTRY_STEPS - 1) * ((1 << 0) | (1 << 5) | (1 << 10))) << 16
#: Keys from this many bins up may wrap around int64.
KEY_WRAP = 2.0 ** 62
