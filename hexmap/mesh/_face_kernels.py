"""Numba kernel of :func:`hexmap.mesh.topology.unique_faces` on large meshes: the faces'
sort keys.

numpy's form (``_sorted_keys``: fancy indexing of the cells' faces, min / max networks
and an ``argmin`` over 6e6 rows) took ~1.3 s of the ~2.6 s ``unique_faces`` spends on 1e6
cells; this gives the same keys and directions in ~0.2 s.  (``np.lexsort`` of the keys
stays: the faces of consecutive cells come nearly sorted, which its merge sort exploits,
0.4 s, where a radix sort took 1.2 s.)  Its numpy twin is in ``tests/test_topology.py``.
"""

from hexmap._numba import njit, prange
from hexmap.cell import reference as ref

#: :data:`hexmap.cell.reference.FACES` (kernel modules import only ``reference``).
_FACES = ref.FACES.copy()


@njit(cache=True, parallel=True)
def face_keys(cells, base, k_hi, k_lo, direction):
    """Row ``r = 6 c + l`` of each output: face ``l`` of cell ``c``, its 4 point ids sorted
    ``s0 < s1 < s2 < s3`` into ``k_hi = s0 base + s1`` and ``k_lo = s2 base + s3``, and
    ``direction``: after rotating the smallest id first, whether the next id is smaller
    than the previous one (``topology._sorted_keys``, the same min / max network)."""
    for c in prange(cells.shape[0]):
        for f in range(6):
            a = cells[c, _FACES[f, 0]]
            b = cells[c, _FACES[f, 1]]
            d3 = cells[c, _FACES[f, 2]]
            d4 = cells[c, _FACES[f, 3]]
            lo1, hi1 = min(a, b), max(a, b)
            lo2, hi2 = min(d3, d4), max(d3, d4)
            mid1, mid2 = max(lo1, lo2), min(hi1, hi2)
            s0, s3 = min(lo1, lo2), max(hi1, hi2)
            s1, s2 = min(mid1, mid2), max(mid1, mid2)
            r = 6 * c + f
            k_hi[r] = s0 * base + s1
            k_lo[r] = s2 * base + s3
            q0, q1, q2, q3 = a, b, d3, d4
            first = 0                       # argmin: the first smallest
            m = q0
            if q1 < m:
                first, m = 1, q1
            if q2 < m:
                first, m = 2, q2
            if q3 < m:
                first = 3
            nxt = cells[c, _FACES[f, (first + 1) % 4]]
            prv = cells[c, _FACES[f, (first + 3) % 4]]
            direction[r] = nxt < prv
