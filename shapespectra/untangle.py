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
``D = V - V_input`` near them, ``V' = V_input + (1 - phi) D``, round after round until none is
left (:data:`ROUNDS` at most); at ``phi = 1`` a face is the input's own, which nothing turned.

* **How much.** A round raises ``phi`` at the corners of each face still tangled to the least of
  ``c + STEP``, ``c + 2 STEP``, ..., 1 (``c`` the largest raise of its corners so far) at which
  that face and its neighbours across its edges would be untangled were all their corners faded
  at least that much: a guess from the face's own neighbourhood, which the rest of the round
  checks on the whole shape. (Raising by :data:`STEP` a round, as this module did before, took 5
  to 32 rounds on nefertiti under the page's presets, each round re-checking the 7 rings around
  every face still tangled; the guess takes 1 to 9, most of the faces untangled in the first.)
* **How far.** From a raised vertex the fade falls off linearly, by ``c / (SPREAD + 1)`` a ring
  (:data:`SPREAD`), so that no crease is made at the edge of the fade; but along an edge it never
  falls so steeply that its two ends move more than :data:`SHIFT_MAX` of the edge's length
  against each other (a fall ``d phi`` moves them about ``d phi |D|`` apart): where the filter
  moved the surface by many edge lengths, a fall over 7 rings folded the slope of the fade itself,
  and those new folds took round after round. Where the displacement is small against the edges,
  it falls faster, as long as the ends move less than :data:`SHIFT_MIN` of the edge's length
  apart (a tilt of 3 degrees at most): the fade stays near what it undoes.
* **Checked where it changed.** A round recomputes the faces around the vertices whose fade rose
  and decides again those of them, and of their neighbours across an edge, that may have changed.
  Two neighbours can only meet at a sharp fold when one of them turned from its input normal by
  more than its margin (half of what separates its input pairs from a sharp fold, less
  :data:`MARGIN_DEGREES`): only such pairs are measured. The pass over every face that finds the
  tangled ones, paid by every filter, reads the faces once, in order, and measures few pairs.

Vertices the fade does not reach do not move: a shape with no tangled face comes back as it came
(an all-pass filter still returns the input). The positions are computed, and their faces
checked, in the type of ``V`` (float32 for the service's GLB), so that when ``faces_left`` is 0
the shape returned has no tangled face (:meth:`Untangler.tangled_faces` is the same pass).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .diagnostics import FOLD_DEGREES, edge_pairs, normals_apart
from .face_kernels import face_normals

DEFAULT_UNTANGLE = True
"""Whether a filter's output is untangled when a request does not say (the service, the command
line and :meth:`~shapespectra.decomposition.Decomposition.filtered`)."""
STEP = 0.2
"""The steps of the fade at the corners of a face still tangled: a round raises them by a
multiple of it (the least that its neighbourhood says untangles the face)."""
SPREAD = 6
"""Over how many rings the fade falls off to nothing around a vertex, linearly: from its own
fade ``c`` by ``c / (SPREAD + 1)`` a ring (less where :data:`SHIFT_MAX`, more where
:data:`SHIFT_MIN` says)."""
SHIFT_MAX = 0.75
"""The most the fade's fall along an edge may move its ends against each other, in the edge's
length (the fall times the larger displacement of its ends): the fade falls more slowly where the
filter moved the surface far."""
SHIFT_MIN = 0.05
"""Where even a steeper fall moves an edge's ends less than this against each other, in the
edge's length, the fade falls that steeply: it stays near where the filter moved something."""
ROUNDS = 60
"""Rounds at most; faces still tangled after them are reported."""
NEIGHBOURHOOD_HOPS = 3
"""A face of the input is a fold of its own when its normal is more than 90 degrees from the sum
of the normals of the faces within this many vertex-face hops."""
MARGIN_DEGREES = 0.5
"""Taken off each face's margin (half of what separates its input pairs from a sharp fold) before
a pair of faces both within theirs is known not to be one: room for the rounding of the float32
unit normals it is measured against."""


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
        self.reference = np.ascontiguousarray(reference, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        n, m = len(self.reference), len(self.faces)
        self.n = n
        normals = face_normals(self.reference, self.faces)
        incidence = sp.csr_matrix(
            (np.ones(3 * m), (self.faces.ravel(), np.repeat(np.arange(m), 3))), shape=(n, m)
        )
        around = normals
        for _ in range(NEIGHBOURHOOD_HOPS):
            around = incidence.T @ (incidence @ around)
        # a face that may turn: it has an area and agrees with its neighbourhood in the input
        self._may_turn = np.einsum("ij,ij->i", normals, around) > 0
        sides = edge_pairs(self.faces)  # (3 f + k: face f's k-th edge)
        pairs = sides // 3
        keep = ~normals_apart(normals, pairs)  # (a sharp fold of the input is no tangle)
        sides, pairs = sides[keep], pairs[keep]
        # per face: its corners and whether it may turn; its neighbours across its edges (-1: none)
        self._corners = np.empty((m, 4), np.int32)
        self._corners[:, :3] = self.faces
        self._corners[:, 3] = self._may_turn
        self._neighbours = np.full((m, 4), -1, np.int32)
        self._neighbours[pairs[:, 0], sides[:, 0] % 3] = pairs[:, 1]
        self._neighbours[pairs[:, 1], sides[:, 1] % 3] = pairs[:, 0]
        # per face: its unit input normal, and the squared cosine of its margin: a face within
        # its margin of its input normal meets none of its neighbours within theirs at a sharp fold
        length = np.linalg.norm(normals, axis=1)
        unit = np.divide(normals, length[:, None], out=np.zeros_like(normals), where=length[:, None] > 0)
        widest = np.zeros(m)  # the widest angle between a face's input normal and a neighbour's
        _kernels()[2](unit, sides, widest)
        margin = (FOLD_DEGREES - widest) / 2 - MARGIN_DEGREES
        self._normals = np.empty((m, 4), np.float32)
        self._normals[:, :3] = unit
        self._normals[:, 3] = np.where(margin > 0, np.cos(np.radians(np.clip(margin, 0, 90))) ** 2, 2.0)
        rows = self.faces[:, [0, 1, 1, 2, 2, 0]].ravel()
        cols = self.faces[:, [1, 0, 2, 1, 0, 2]].ravel()
        adjacency = sp.csr_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n, n))
        adjacency.sum_duplicates()
        incidence = incidence.tocsr()
        # (indptr, indices) of vertex to vertex and vertex to face, int32
        self._graphs = tuple(
            np.asarray(a, np.int32) for g in (adjacency, incidence) for a in (g.indptr, g.indices)
        )
        self._lengths = np.empty(len(adjacency.indices), np.float32)  # per adjacency entry
        _kernels()[3](self.reference, *self._graphs[:2], self._lengths)
        self._cos = float(np.cos(np.radians(FOLD_DEGREES)))

    @property
    def nbytes(self) -> int:
        """Memory held (the reference, its faces, their neighbours and normals, the adjacency with
        its edges' lengths, and the incidence)."""
        arrays = [self.reference, self.faces, self._may_turn, self._corners, self._neighbours]
        arrays += [self._normals, self._lengths]
        return sum(a.nbytes for a in arrays) + sum(a.nbytes for a in self._graphs)

    def tangled_faces(self, V: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: the tangled faces of ``V`` ``(n, 3)`` (see the module docstring), as
        :meth:`untangle` finds them."""
        m = len(self.faces)
        state = np.empty(m, np.uint8)
        _kernels()[0](
            _positions(V),
            self._corners,
            self._neighbours,
            self._normals,
            self._cos,
            state,
            np.empty(m, np.int32),
        )
        return (state & _TANGLED) != 0

    def untangle(self, V: np.ndarray) -> Untangled:
        """``V`` ``(n, 3)``, a filtered shape of the reference, with the filter faded where it
        tangles (see the module docstring); ``V`` itself when nothing is tangled."""
        out, found, left, moved = _kernels()[1](
            _positions(V),
            self.reference,
            self._corners,
            self._neighbours,
            self._normals,
            self._lengths,
            *self._graphs,
            self._cos,
            STEP,
            1.0 / (SPREAD + 1),
            SHIFT_MAX,
            SHIFT_MIN,
            ROUNDS,
        )
        if not found:
            return Untangled(V)
        return Untangled(out, int(found), int(left), int(moved))


def _positions(V: np.ndarray) -> np.ndarray:
    """``V`` as the kernels take it: C-contiguous float32 or float64 (others as float64)."""
    V = np.asarray(V)
    return np.ascontiguousarray(V if V.dtype in (np.float32, np.float64) else V.astype(np.float64))


def untangled(
    V: np.ndarray, gains: np.ndarray, untangler: Callable[[], Untangler], wanted: bool = DEFAULT_UNTANGLE
) -> Untangled:
    """The rule for every filter's output: ``V`` ``(n, 3)``, filtered with ``gains`` ``(B,)``,
    untangled by ``untangler()`` when ``wanted``, and never for an all-pass filter (every gain 1),
    which returns the input as it is."""
    if not wanted or np.all(np.asarray(gains) == 1.0):
        return Untangled(V)
    return untangler().untangle(V)


# -- the kernels, compiled ------------------------------------------------------------------------

# a face's state bits
_FLIPPED = 1  # turned more than 90 degrees from its input normal (and it may turn)
_OUTSIDE = 2  # farther from its input normal than its margin: its pairs are measured
_TANGLED = 4
_RECOMPUTE = 8  # queued this round to be recomputed
_DECIDE = 16  # queued this round to be decided again
# a vertex's flags
_QUEUED = 1
_TOUCHED = 2


def _normal(X, T, f):
    """Face ``f``'s ``(X[j] - X[i]) x (X[k] - X[i])``, in float64."""
    i, j, k = T[f, 0], T[f, 1], T[f, 2]
    px, py, pz = np.float64(X[i, 0]), np.float64(X[i, 1]), np.float64(X[i, 2])
    ax, ay, az = X[j, 0] - px, X[j, 1] - py, X[j, 2] - pz
    bx, by, bz = X[k, 0] - px, X[k, 1] - py, X[k, 2] - pz
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _apart(ax, ay, az, bx, by, bz, cos):
    """Whether two normals are more than a sharp fold apart (a zero one is apart from nothing)."""
    dot = ax * bx + ay * by + az * bz
    if dot >= 0.0 and cos < 0.0:
        return False
    return dot < cos * np.sqrt((ax * ax + ay * ay + az * az) * (bx * bx + by * by + bz * bz))


def _state_of(nx, ny, nz, T, U, f):
    """The :data:`_FLIPPED` and :data:`_OUTSIDE` bits of face ``f`` with normal ``n``."""
    d = nx * U[f, 0] + ny * U[f, 1] + nz * U[f, 2]
    if d <= 0.0:
        return _OUTSIDE | _FLIPPED if T[f, 3] else _OUTSIDE
    if d * d < U[f, 3] * (nx * nx + ny * ny + nz * nz):
        return _OUTSIDE
    return 0


def _detect_py(V, T, G, U, cos, state, outside):
    """Every face's state in ``V``, :data:`_TANGLED` among it; the number tangled."""
    m = T.shape[0]
    n_outside = 0
    found = 0
    for f in range(m):
        nx, ny, nz = _normal(V, T, f)
        s = _state_of(nx, ny, nz, T, U, f)
        if s & _FLIPPED:
            s |= _TANGLED
            found += 1
        state[f] = s
        if s & _OUTSIDE:
            outside[n_outside] = f
            n_outside += 1
    for q in range(n_outside):
        f = outside[q]
        nx, ny, nz = _normal(V, T, f)
        for c in range(3):
            g = G[f, c]
            if g < 0 or (state[g] & _OUTSIDE and g > f):
                continue  # (a pair of two faces outside their margins is measured from the later)
            gx, gy, gz = _normal(V, T, g)
            if _apart(nx, ny, nz, gx, gy, gz, cos):
                if not state[f] & _TANGLED:
                    state[f] |= _TANGLED
                    found += 1
                if not state[g] & _TANGLED:
                    state[g] |= _TANGLED
                    found += 1
    return found


def _faded_normal(V, ref, fade, t, T, f):
    """Face ``f``'s normal with every corner faded at least ``t``."""
    i, j, k = T[f, 0], T[f, 1], T[f, 2]
    si, sj, sk = 1.0 - max(fade[i], t), 1.0 - max(fade[j], t), 1.0 - max(fade[k], t)
    px = ref[i, 0] + si * (V[i, 0] - ref[i, 0])
    py = ref[i, 1] + si * (V[i, 1] - ref[i, 1])
    pz = ref[i, 2] + si * (V[i, 2] - ref[i, 2])
    ax = ref[j, 0] + sj * (V[j, 0] - ref[j, 0]) - px
    ay = ref[j, 1] + sj * (V[j, 1] - ref[j, 1]) - py
    az = ref[j, 2] + sj * (V[j, 2] - ref[j, 2]) - pz
    bx = ref[k, 0] + sk * (V[k, 0] - ref[k, 0]) - px
    by = ref[k, 1] + sk * (V[k, 1] - ref[k, 1]) - py
    bz = ref[k, 2] + sk * (V[k, 2] - ref[k, 2]) - pz
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _needed(V, ref, T, G, U, cos, fade, f, t, step):
    """The least ``t + k step`` (``k >= 1``; 1 at most) at which face ``f`` is neither turned over
    nor at a sharp fold with a neighbour, every corner of them faded at least that much."""
    while True:
        t = min(1.0, t + step)
        if t >= 1.0:
            return 1.0
        nx, ny, nz = _faded_normal(V, ref, fade, t, T, f)
        fine = not (T[f, 3] and nx * U[f, 0] + ny * U[f, 1] + nz * U[f, 2] <= 0.0)
        for c in range(3):
            g = G[f, c]
            if fine and g >= 0:
                gx, gy, gz = _faded_normal(V, ref, fade, t, T, g)
                fine = not _apart(nx, ny, nz, gx, gy, gz, cos)
        if fine:
            return t


def _widest_py(unit, sides, out):
    """Per face, the widest angle in degrees between its unit normal and a neighbour's across one
    of ``sides`` (pairs of ``3 face + edge``); 180 with a face without area."""
    for e in range(sides.shape[0]):
        a, b = sides[e, 0] // 3, sides[e, 1] // 3
        la = unit[a, 0] * unit[a, 0] + unit[a, 1] * unit[a, 1] + unit[a, 2] * unit[a, 2]
        lb = unit[b, 0] * unit[b, 0] + unit[b, 1] * unit[b, 1] + unit[b, 2] * unit[b, 2]
        degrees = 180.0
        if la > 0.0 and lb > 0.0:
            c = unit[a, 0] * unit[b, 0] + unit[a, 1] * unit[b, 1] + unit[a, 2] * unit[b, 2]
            degrees = np.degrees(np.arccos(min(1.0, max(-1.0, c))))
        out[a] = max(out[a], degrees)
        out[b] = max(out[b], degrees)


def _lengths_py(ref, ptr, idx, out):
    """The length of each edge of the adjacency ``(ptr, idx)``."""
    for v in range(ptr.shape[0] - 1):
        for q in range(ptr[v], ptr[v + 1]):
            w = idx[q]
            dx, dy, dz = ref[w, 0] - ref[v, 0], ref[w, 1] - ref[v, 1], ref[w, 2] - ref[v, 2]
            out[q] = np.sqrt(dx * dx + dy * dy + dz * dz)


def _untangle_py(
    V, ref, T, G, U, lengths, vv_ptr, vv_idx, vf_ptr, vf_idx, cos, step, drop, shift_max, shift_min, rounds
):
    """The untangled positions (in ``V``'s type; empty when nothing is tangled), the faces found
    and left tangled, and the vertices moved (see the module docstring)."""
    n, m = V.shape[0], T.shape[0]
    state = np.empty(m, np.uint8)
    decide = np.empty(m, np.int32)  # the faces to decide again this round (first: a scratch list)
    found = _detect_py(V, T, G, U, cos, state, decide)
    if found == 0:
        return V[:0].copy(), 0, 0, 0
    tangled = np.empty(m, np.int32)
    n_tangled = 0
    for f in range(m):
        if state[f] & _TANGLED:
            tangled[n_tangled] = f
            n_tangled += 1
    X = V.copy()  # the positions as returned, in V's type: the faces are checked in them
    fade = np.zeros(n)
    slope = np.zeros(n)  # how much the fade falls per ring from here: its source's core times drop
    core = np.zeros(n)  # the fade raised at a vertex itself
    wanted = np.zeros(n)
    size = np.empty(n)  # |D|
    for v in range(n):
        dx, dy, dz = V[v, 0] - ref[v, 0], V[v, 1] - ref[v, 1], V[v, 2] - ref[v, 2]
        size[v] = np.sqrt(dx * dx + dy * dy + dz * dz)
    flags = np.zeros(n, np.uint8)
    queue = np.empty(n, np.int32)  # a ring buffer of the vertices whose fade rose, to spread it
    touched = np.empty(n, np.int32)
    n_touched = 0
    recompute = np.empty(m, np.int32)
    for _ in range(rounds):
        # the fade each tangled face's corners need, as its neighbourhood says
        for q in range(n_tangled):
            f = tangled[q]
            c0 = max(core[T[f, 0]], core[T[f, 1]], core[T[f, 2]])
            t = _needed(V, ref, T, G, U, cos, fade, f, c0, step)
            for c in range(3):
                wanted[T[f, c]] = max(wanted[T[f, c]], t)
        head = tail = count = 0
        rose = False
        for q in range(n_tangled):
            f = tangled[q]
            for c in range(3):
                v = T[f, c]
                value = wanted[v]
                if value == 0.0:
                    continue  # (this round's already)
                wanted[v] = 0.0
                if value > core[v]:
                    core[v] = value
                    rose = True
                if value > fade[v]:
                    fade[v] = value
                    slope[v] = value * drop
                    if not flags[v] & _QUEUED:
                        flags[v] |= _QUEUED
                        queue[tail] = v
                        tail = tail + 1 if tail + 1 < n else 0
                        count += 1
        if not rose:
            break  # (every corner of the faces left at the input's own)
        # out over the rings; each vertex as it is reached: its position, its faces to recompute
        n_recompute = 0
        while count > 0:
            v = queue[head]
            head = head + 1 if head + 1 < n else 0
            count -= 1
            flags[v] &= ~_QUEUED
            keep = 1.0 - fade[v]
            for d in range(3):
                X[v, d] = ref[v, d] + keep * (V[v, d] - ref[v, d])
            if not flags[v] & _TOUCHED:
                flags[v] |= _TOUCHED
                touched[n_touched] = v
                n_touched += 1
            for q in range(vf_ptr[v], vf_ptr[v + 1]):
                f = vf_idx[q]
                if not state[f] & _RECOMPUTE:
                    state[f] |= _RECOMPUTE
                    recompute[n_recompute] = f
                    n_recompute += 1
            value, fall = fade[v], slope[v]
            here = size[v]
            for q in range(vv_ptr[v], vv_ptr[v + 1]):
                w = vv_idx[q]
                edge_fall = fall
                far = max(here, size[w])
                if far > 0.0:
                    per = lengths[q] / far  # the fall that moves the edge's ends one length apart
                    edge_fall = min(max(fall, shift_min * per), shift_max * per)
                reach = value - edge_fall
                if reach > 1e-9 and reach > fade[w] + 1e-12:
                    fade[w] = reach
                    slope[w] = fall
                    if not flags[w] & _QUEUED:
                        flags[w] |= _QUEUED
                        queue[tail] = w
                        tail = tail + 1 if tail + 1 < n else 0
                        count += 1
        # the faces that moved, then they and their neighbours decided again
        n_decide = 0
        for q in range(n_recompute):
            f = recompute[q]
            nx, ny, nz = _normal(X, T, f)
            s = (state[f] & ~(_FLIPPED | _OUTSIDE | _RECOMPUTE)) | _state_of(nx, ny, nz, T, U, f)
            if s & _FLIPPED and not s & _DECIDE:
                s |= _DECIDE
                decide[n_decide] = f
                n_decide += 1
            for c in range(3):
                g = G[f, c]
                # (a pair of faces both within their margins is no sharp fold, nor was it before
                # unless one of them was tangled, and those are decided again below)
                if g >= 0 and not state[g] & _DECIDE and (s & _OUTSIDE or state[g] & _OUTSIDE):
                    state[g] |= _DECIDE
                    decide[n_decide] = g
                    n_decide += 1
                    if not s & _DECIDE:
                        s |= _DECIDE
                        decide[n_decide] = f
                        n_decide += 1
            state[f] = s
        for q in range(n_tangled):
            f = tangled[q]
            if not state[f] & _DECIDE:
                state[f] |= _DECIDE
                decide[n_decide] = f
                n_decide += 1
        n_tangled = 0
        for q in range(n_decide):
            f = decide[q]
            s = state[f] & ~_DECIDE
            state[f] = s
            bad = s & _FLIPPED != 0
            if not bad:
                measured = False
                for c in range(3):
                    g = G[f, c]
                    if not bad and g >= 0 and (s & _OUTSIDE or state[g] & _OUTSIDE):
                        if not measured:
                            nx, ny, nz = _normal(X, T, f)
                            measured = True
                        gx, gy, gz = _normal(X, T, g)
                        bad = _apart(nx, ny, nz, gx, gy, gz, cos)
            if bad:
                tangled[n_tangled] = f
                n_tangled += 1
        if n_tangled == 0:
            break
    moved = 0
    for q in range(n_touched):
        v = touched[q]
        if X[v, 0] != V[v, 0] or X[v, 1] != V[v, 1] or X[v, 2] != V[v, 2]:
            moved += 1
    return X, found, n_tangled, moved


@functools.cache
def _kernels():
    """The detection, the fade and two loops of :class:`Untangler`'s set-up compiled (or loaded
    from numba's cache) on first use."""
    import numba

    from .face_kernels import announce_compiling

    announce_compiling(_untangle_py)
    for name in ("_normal", "_apart", "_state_of", "_faded_normal", "_needed"):
        globals()[name] = numba.njit(cache=True, nogil=True, inline="always")(globals()[name])
    detect = numba.njit(cache=True, nogil=True)(_detect_py)
    globals()["_detect_py"] = detect
    return (detect, *(numba.njit(cache=True, nogil=True)(f) for f in (_untangle_py, _widest_py, _lengths_py)))


def compile_now() -> None:
    """Compile the kernels (or load them from numba's cache) now rather than in the first filter
    that tangles, for float64 and float32 shapes."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    untangler = Untangler(V, F)
    for dtype in (np.float64, np.float32):
        untangler.untangle((V * [1, 1, -1]).astype(dtype))
        untangler.tangled_faces(V.astype(dtype))
