"""Untangling a filtered shape: where a filter would turn the surface over, it is faded out.

On a scan, the TV flows turn some faces over (``docs/folds.md``): a thin part (the rim of an
ear) is pushed through itself as its two sides move toward each other, and the
flow's own states have these flips from its first step, where the linear baseline has none. The
faces stay smooth with their neighbours: the surface turned, not only its triangulation, so
moving vertices within the surface cannot undo it (tried: tangential relaxation took m1's 496
flips on nefertiti to 490). What does is less of the filter where it folds.

:class:`Untangler` finds the faces of a filtered shape ``V`` that are tangled: turned more than 90
degrees from the input's face (unless that face was itself a fold of the input, at odds with its
neighbourhood) or meeting a neighbour at a sharp fold the input does not have
(:data:`~shapespectra.diagnostics.FOLD_DEGREES`). It then fades the filter's displacement
``D = V - V_input`` near them, ``V' = V_input + (1 - phi) D``, with ``phi`` raised by
:data:`STEP` at the vertices of the faces still tangled, round after round, and falling off
linearly over :data:`SPREAD` rings around them so that no crease is made at the edge of the fade;
at ``phi = 1`` a face is the input's own, which nothing turned. Vertices farther than that from a
tangled face do not move: a shape with no tangled face comes back as it came (an all-pass filter
still returns the input).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .diagnostics import FOLD_DEGREES, face_pairs, normals_apart
from .face_kernels import face_normals

DEFAULT_UNTANGLE = True
"""Whether a filter's output is untangled when a request does not say (the service, the command
line and :meth:`~shapespectra.decomposition.Decomposition.filtered`)."""
STEP = 0.2
"""How much of the filter a round takes back at the vertices of a face still tangled."""
SPREAD = 6
"""Over how many rings the fade falls off to nothing around a vertex, linearly: from its own
fade ``c`` by ``c / (SPREAD + 1)`` a ring."""
ROUNDS = 60
"""Rounds at most; faces still tangled after them are reported."""
NEIGHBOURHOOD_HOPS = 3
"""A face of the input is a fold of its own when its normal is more than 90 degrees from the sum
of the normals of the faces within this many vertex-face hops."""


@dataclass
class Untangled:
    """What :meth:`Untangler.untangle` did.

    Attributes
    ----------
    vertices : (n, 3) the untangled shape (the array given when nothing was tangled)
    faces_found : faces tangled in the filtered shape
    faces_left : faces still tangled afterwards
    vertices_moved : vertices where the filter was faded
    """

    vertices: np.ndarray
    faces_found: int = 0
    faces_left: int = 0
    vertices_moved: int = 0

    def summary(self) -> dict[str, int]:
        return {
            "faces_found": self.faces_found,
            "faces_left": self.faces_left,
            "vertices_moved": self.vertices_moved,
        }


class Untangler:
    """Untangles shapes filtered from one input.

    Parameters
    ----------
    reference : (n, 3) the input's vertices (the all-pass shape)
    faces : (m, 3) int
    """

    def __init__(self, reference: np.ndarray, faces: np.ndarray):
        self.reference = np.asarray(reference, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        n, m = len(self.reference), len(self.faces)
        self.n = n
        normals = face_normals(self.reference, self.faces)
        self._normals = normals
        incidence = sp.csr_matrix(
            (np.ones(3 * m), (self.faces.ravel(), np.repeat(np.arange(m), 3))), shape=(n, m)
        )
        around = normals
        for _ in range(NEIGHBOURHOOD_HOPS):
            around = incidence.T @ (incidence @ around)
        # a face that may turn: it has an area and agrees with its neighbourhood in the input
        self._may_turn = np.einsum("ij,ij->i", normals, around) > 0
        self._pairs = face_pairs(self.faces)
        self._cos = np.cos(np.radians(FOLD_DEGREES))
        self._sharp_before = normals_apart(normals, self._pairs)
        rows = self.faces[:, [0, 1, 1, 2, 2, 0]].ravel()
        cols = self.faces[:, [1, 0, 2, 1, 0, 2]].ravel()
        adjacency = sp.csr_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n, n))
        adjacency.sum_duplicates()
        incidence = incidence.tocsr()
        e = len(self._pairs)
        face_pairs_ = sp.csr_matrix(
            (np.ones(2 * e, np.int8), (self._pairs.T.ravel(), np.tile(np.arange(e), 2))), shape=(m, e)
        )
        # (indptr, indices) of vertex to vertex, vertex to face and face to its edges' pairs, int64
        self._graphs = tuple(
            np.asarray(a, np.int64)
            for g in (adjacency, incidence, face_pairs_)
            for a in (g.indptr, g.indices)
        )

    @property
    def nbytes(self) -> int:
        """Memory held (the reference, its normals, the adjacency and incidence)."""
        arrays = [self.reference, self.faces, self._normals, self._may_turn, self._pairs, self._sharp_before]
        return sum(a.nbytes for a in arrays) + sum(a.nbytes for a in self._graphs)

    def tangled_faces(self, V: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: the tangled faces of ``V`` ``(n, 3)`` (see the module docstring)."""
        normals = face_normals(np.asarray(V, np.float64), self.faces)
        tangled = self._may_turn & (np.einsum("ij,ij->i", normals, self._normals) <= 0)
        sharp = normals_apart(normals, self._pairs)
        tangled[self._pairs[sharp & ~self._sharp_before].ravel()] = True
        return tangled

    def untangle(self, V: np.ndarray) -> Untangled:
        """``V`` ``(n, 3)``, a filtered shape of the reference, with the filter faded where it
        tangles (see the module docstring); ``V`` itself when nothing is tangled."""
        displacement = np.asarray(V, np.float64) - self.reference
        fade, found, left = _kernel()(
            self.reference,
            displacement,
            self.faces,
            self._normals,
            self._may_turn,
            self._pairs,
            self._sharp_before,
            self._cos,
            *self._graphs,
            STEP,
            1.0 / (SPREAD + 1),
            ROUNDS,
        )
        if not found:
            return Untangled(V)
        moved = np.flatnonzero(fade > 0)
        out = np.array(V, copy=True)
        out[moved] = self.reference[moved] + (1 - fade[moved, None]) * displacement[moved]
        return Untangled(out, int(found), int(left), len(moved))


def untangled(
    V: np.ndarray, gains: np.ndarray, untangler: Callable[[], Untangler], wanted: bool = DEFAULT_UNTANGLE
) -> Untangled:
    """The rule for every filter's output: ``V`` ``(n, 3)``, filtered with ``gains`` ``(B,)``,
    untangled by ``untangler()`` when ``wanted``, and never for an all-pass filter (every gain 1),
    which returns the input as it is."""
    if not wanted or np.all(np.asarray(gains) == 1.0):
        return Untangled(V)
    return untangler().untangle(V)


# -- the fade, compiled ---------------------------------------------------------------------------


def _raise(v, value, fall, fade, slope, changed_flag, changed, queued_vertex, queue, ends):
    """Vertex ``v``'s fade up to ``value``, falling by ``fall`` a ring from there: it is listed as
    changed (``ends[0]`` of them) and queued to spread (the ring buffer's tail ``ends[1]``)."""
    fade[v] = value
    slope[v] = fall
    if not changed_flag[v]:
        changed_flag[v] = True
        changed[ends[0]] = v
        ends[0] += 1
    if not queued_vertex[v]:
        queued_vertex[v] = True
        queue[ends[1] % len(queue)] = v
        ends[1] += 1


def _fade_py(
    ref,
    D,
    F,
    N0,
    may_turn,
    pairs,
    sharp_before,
    cos,
    vv_ptr,
    vv_idx,
    vf_ptr,
    vf_idx,
    fp_ptr,
    fp_idx,
    step,
    drop,
    rounds,
):
    n, m = ref.shape[0], F.shape[0]
    fade = np.zeros(n)
    core = np.zeros(n)
    slope = np.zeros(n)  # how much the fade falls per ring from here: its source's core times drop
    N = np.empty((m, 3))
    flipped = np.zeros(m, np.bool_)
    for f in range(m):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        px, py, pz = ref[i, 0] + D[i, 0], ref[i, 1] + D[i, 1], ref[i, 2] + D[i, 2]
        ax, ay, az = ref[j, 0] + D[j, 0] - px, ref[j, 1] + D[j, 1] - py, ref[j, 2] + D[j, 2] - pz
        bx, by, bz = ref[k, 0] + D[k, 0] - px, ref[k, 1] + D[k, 1] - py, ref[k, 2] + D[k, 2] - pz
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        N[f, 0], N[f, 1], N[f, 2] = nx, ny, nz
        flipped[f] = may_turn[f] and nx * N0[f, 0] + ny * N0[f, 1] + nz * N0[f, 2] <= 0.0
    sharp = np.zeros(pairs.shape[0], np.bool_)
    tangled = flipped.copy()
    for e in range(pairs.shape[0]):
        if sharp_before[e]:
            continue
        a, b = pairs[e, 0], pairs[e, 1]
        dot = N[a, 0] * N[b, 0] + N[a, 1] * N[b, 1] + N[a, 2] * N[b, 2]
        if dot >= 0.0 and cos < 0.0:
            continue  # (a sharp fold has the normals more than 90 degrees apart)
        la = np.sqrt(N[a, 0] ** 2 + N[a, 1] ** 2 + N[a, 2] ** 2)
        lb = np.sqrt(N[b, 0] ** 2 + N[b, 1] ** 2 + N[b, 2] ** 2)
        if dot < cos * la * lb:
            sharp[e] = True
            tangled[a] = True
            tangled[b] = True
    tangled_list = np.flatnonzero(tangled)
    found = len(tangled_list)
    if found == 0:
        return fade, 0, 0
    hit = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)  # a ring buffer of the vertices whose fade rose, to spread it
    queued_vertex = np.zeros(n, np.bool_)
    changed = np.empty(n, np.int64)  # the vertices whose fade rose this round
    changed_flag = np.zeros(n, np.bool_)
    faces = np.empty(m, np.int64)  # the faces to check again this round
    queued_face = np.zeros(m, np.bool_)
    ends = np.zeros(2, np.int64)
    for _ in range(rounds):
        # more fade at the vertices of the faces still tangled, then out over the rings
        head = 0
        ends[:] = 0  # (changed vertices, queue's tail)
        for f in tangled_list:
            for k in range(3):
                v = F[f, k]
                if hit[v]:
                    continue
                hit[v] = True
                core[v] = min(1.0, core[v] + step)
                if core[v] > fade[v]:
                    _raise(
                        v,
                        core[v],
                        core[v] * drop,
                        fade,
                        slope,
                        changed_flag,
                        changed,
                        queued_vertex,
                        queue,
                        ends,
                    )
        for f in tangled_list:
            for k in range(3):
                hit[F[f, k]] = False
        while head < ends[1]:
            v = queue[head % n]
            head += 1
            queued_vertex[v] = False
            reach = fade[v] - slope[v]
            if reach <= 1e-9:
                continue
            for j in range(vv_ptr[v], vv_ptr[v + 1]):
                w = vv_idx[j]
                if reach > fade[w] + 1e-12:
                    _raise(w, reach, slope[v], fade, slope, changed_flag, changed, queued_vertex, queue, ends)
        # the faces around the vertices that moved, then their neighbours across an edge
        n_faces = 0
        for c in range(ends[0]):
            v = changed[c]
            changed_flag[v] = False
            for j in range(vf_ptr[v], vf_ptr[v + 1]):
                f = vf_idx[j]
                if not queued_face[f]:
                    queued_face[f] = True
                    faces[n_faces] = f
                    n_faces += 1
        moved_faces = n_faces
        for q in range(moved_faces):
            f = faces[q]
            i, j, k = F[f, 0], F[f, 1], F[f, 2]
            si, sj, sk = 1.0 - fade[i], 1.0 - fade[j], 1.0 - fade[k]
            px, py, pz = ref[i, 0] + si * D[i, 0], ref[i, 1] + si * D[i, 1], ref[i, 2] + si * D[i, 2]
            ax = ref[j, 0] + sj * D[j, 0] - px
            ay = ref[j, 1] + sj * D[j, 1] - py
            az = ref[j, 2] + sj * D[j, 2] - pz
            bx = ref[k, 0] + sk * D[k, 0] - px
            by = ref[k, 1] + sk * D[k, 1] - py
            bz = ref[k, 2] + sk * D[k, 2] - pz
            N[f, 0], N[f, 1], N[f, 2] = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            flipped[f] = may_turn[f] and N[f, 0] * N0[f, 0] + N[f, 1] * N0[f, 1] + N[f, 2] * N0[f, 2] <= 0.0
        for q in range(moved_faces):
            f = faces[q]
            for j in range(fp_ptr[f], fp_ptr[f + 1]):
                e = fp_idx[j]
                a, b = pairs[e, 0], pairs[e, 1]
                dot = N[a, 0] * N[b, 0] + N[a, 1] * N[b, 1] + N[a, 2] * N[b, 2]
                la = np.sqrt(N[a, 0] ** 2 + N[a, 1] ** 2 + N[a, 2] ** 2)
                lb = np.sqrt(N[b, 0] ** 2 + N[b, 1] ** 2 + N[b, 2] ** 2)
                sharp[e] = dot < cos * la * lb and not sharp_before[e]
                g = b if a == f else a
                if not queued_face[g]:
                    queued_face[g] = True
                    faces[n_faces] = g
                    n_faces += 1
        for f in tangled_list:
            if not queued_face[f]:
                queued_face[f] = True
                faces[n_faces] = f
                n_faces += 1
        left = 0
        for q in range(n_faces):
            f = faces[q]
            queued_face[f] = False
            bad = flipped[f]
            for j in range(fp_ptr[f], fp_ptr[f + 1]):
                bad = bad or sharp[fp_idx[j]]
            tangled[f] = bad
            if bad:
                faces[left] = f  # (q >= left: a face not yet read is never overwritten)
                left += 1
        tangled_list = faces[:left].copy()
        if left == 0:
            break
    return fade, found, len(tangled_list)


@functools.cache
def _kernel():
    """The fade compiled (or loaded from numba's cache) on first use."""
    import numba

    from .face_kernels import announce_compiling

    announce_compiling(_fade_py)
    globals()["_raise"] = numba.njit(cache=True, nogil=True, inline="always")(_raise)
    return numba.njit(cache=True, nogil=True)(_fade_py)


def compile_now() -> None:
    """Compile the fade (or load it from numba's cache) now rather than in the first filter that
    tangles."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    Untangler(V, F).untangle(V * [1, 1, -1])
