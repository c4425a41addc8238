"""The proven optimum over all C(N, 4) quadruples of one boundary: a certificate for the GA.

    tiles     colex ranks of tile multisets (the boxes and the triples), 64-bit counts
    triples   the triple cache: every test of a quadruple as a function of its triples
    boxes     one box of quadruples: counted, scanned for its best, or evaluated exactly
    robust    robust closure box by box: the face filter, and the bounds that rank a frame
              where nothing is feasible
    box_search the traced branch and bound over one boundary's boxes (``BoxSearch``): its
              tables and bounds, and the box visits of the three passes
    search    ``exhaustive``: the enumeration as one compiled program (``prove``), and its API
    result    ``ExhaustiveResult``, and the program's outputs packed for one host transfer
    batch     ``exhaustive_batch``: many frames in one program, over devices; ``warm_incumbents``

:func:`exhaustive` enumerates every grasp i < j < k < l of a boundary with N points inside
one jit-compiled program and returns the best one under the GA's own ranking
(``objective.fitness``): feasible grasps (four distinct contacts at least
``min_separation_mm`` apart, not all collinear, both moment senses, exact form closure, on
points that may be contacts: ``Boundary.graspable``)
by the paper's value, or by the epsilon quality with ``objective="epsilon"``; infeasible
grasps below all feasible ones.

Method: every test is a function of a triple
--------------------------------------------
Each of the four cofactors c_m = (-1)^(m+1) det(W without column m) of a quadruple
depends on three contacts only. With F(a, b, c) = r_a d_bc - r_b d_ac + r_c d_ab
(r = m / rho, d_xy the 2x2 minor of the force directions; the float32 expression of
``closure.cofactors_of_contacts``, which is called to evaluate it) the cofactors of
i < j < k < l are

    c_0 = F(j, k, l),  c_1 = -F(i, k, l),  c_2 = F(i, j, l),  c_3 = -F(i, j, k),

and form closure is "all four beyond the tolerance, one sign". The collinearity test
(u2) is a test of the four triples, the separation test (u1) one of the six pairs, each
inside some triple, the graspable test (u5) one of the four points, and form closure implies both moment senses (u3: W c = 0 with c > 0
makes sum_m c_m m_m / rho = 0, which needs both signs). So the feasibility of a
quadruple is the AND of four facts about its triples.

The index range is cut into tiles of T points (``tile``, default 16). For every
tile triple A <= B <= C one pass computes the T^3 tensor of F once and keeps one byte per
index triple (a, b, c) (bit 0: F > tol, bit 1: F < -tol, bit 2: maybe collinear; the byte
is 0 unless a < b < c < N, all three pairs are separated and all three points may be
contacts, ``Boundary.graspable``), and the same bits packed along c into uint32 words. The
quadruples are then enumerated in boxes of tiles I <= J <= K <= L (T^4 slots; the multisets are ranked in colex order, so the boxes of a
smaller N are a prefix): for each (i, j, k) of a box, the AND of three words (those of
(i, j, l), (i, k, l), (j, k, l)), chosen by the sign of c_3, has one bit per l of the tile
at which the quadruple is in form closure; popcount counts them. A box thus costs O(T^3)
word operations for T^4 quadruples, and for most boxes nothing but the count is needed:
the objective is evaluated quadruple by quadruple (exactly as ``objective.terms_of_contacts`` does:
(|m_i| + |m_j| + |m_k| + |m_l|) / (N_cw - N_ccw + 0.01), or the smallest face epsilon)
only in boxes whose upper bound reaches the running best (see Bounds below); the boxes are visited in decreasing order of that bound, so few
are. The boxes form one ``lax.while_loop`` whose carry holds the running best and the counts: nothing
returns to the host between boxes; N (``boundary.count``) and the separation are traced,
so every boundary of a bucket shares one compiled program.

The collinearity bit is a superset of the exact test (|cross| <= 2e-6 times the largest
squared distance on the boundary, the exact one uses the largest of the quadruple): the
rare box holding a closed grasp whose four triples all carry the bit is re-evaluated with
``objective.terms_of_contacts`` itself. Counts and the optimum agree with ``paper_terms``
evaluated on every quadruple.

Ties: among quadruples of equal key the lexicographically smallest (i, j, k, l) wins (a
box's maxima are taken in row-major, i.e. lexicographic, order, and candidates from
different boxes are merged by (key, then indices)). When no quadruple is feasible, an
exact pass ranks all by their number of violated constraints (``objective.fitness``), ties
again to the smallest quadruple. The within-1% count is a second pass over the boxes whose bound
reaches 99% of the optimum (paper: quadruple by quadruple; epsilon: epsilon >= t iff all
four faces reach t, so it is the popcount of codes rebuilt with the faces below t
cleared).

Bounds: paper: for each box the largest, over the moment-sign patterns a feasible
quadruple may have (u3: both senses; N_cw - N_ccw = d >= 0, else the value is <= 0), of
(M_s1(I) + M_s2(J) + M_s3(K) + M_s4(L)) / (d + 0.01), M_s(t) the largest |m| of sign s in
tile t (``boxes.paper_bounds``: summed in the keys' own float32 order, so it holds in
float32 up to an ulp of the quotient); epsilon: the smallest of the four tile triples' largest face epsilon. Both are
padded by 1e-5 of their magnitude.

Warm starts and proofs without counts: ``exhaustive(..., incumbent=, count=False)``
evaluates candidate quadruples (e.g. the previous frame's grasp carried onto this boundary,
``warm_incumbents``) exactly first; the top_k-th best feasible key q among them, less a
1e-5 relative slack, is a floor phi. The boxes are visited in decreasing bound order and
the search stops at the first box whose bound U is below max(running top_k-th key, phi):
every later box has U no larger, so none can hold a quadruple of the answer. A box whose
bound *equals* the floor is still opened, so a tie with smaller indices than the incumbent
is found and the lexicographic rule gives the cold answer, bit for bit. The stop is
certified when the search ends with its top_k-th key >= phi (then the cold optimum, being
>= that key, lies in an opened box); otherwise (the incumbent's exact evaluation and the
box path disagreeing beyond the slack: never seen) it runs again without the floor. Without
counts the paper objective also needs no triple cache (its bound is per tile): each opened
box computes its four tile triples' codes. ``exhaustive_batch`` proves many frames of a
bucket in one program (``lax.map`` over frames, so each keeps its own branch and bound),
split over devices as ``ga.solve_batch`` is.

Robust closure (``robust``): a closed quadruple is robust when its smallest face distance
exceeds the largest eta of its four contacts, which every box with a closed quadruple must
test quadruple by quadruple. Each face must then also exceed the eta of its own three
points: an opened box's four triples with the sign bits of the faces that do not cleared
are counted first, and a box whose count is 0 holds no robust quadruple and is not scanned.
A frame where nothing is feasible ranks its grasps by the GA's fitness, in which a closed
grasp short of the margin is one violation less 0.9 r^2 / (1 + r^2), r = epsilon / eta:
while nothing is feasible each box with a closed quadruple records the largest r among them
(its dense scan), and the exact ranking visits the boxes in decreasing order of the fitness
that bounds, stopping below the list (boxes without a closed quadruple bound it by -1e20,
one violation; with none anywhere every box is ranked, as without robust closure).

Memory: the triple cache holds about C(N/T + 2, 3) (T^3 + 12 T^2) bytes, the box tables
about 40 bytes a box (43 MB in all for a 512-point bucket, 342 MB for 1024, the largest
bucket accepted); a box's work arrays are a few hundred kB.
"""
from .batch import (
                     WARM_REACH,
                     exhaustive_batch,
                     exhaustive_batch_program,
                     warm_incumbents,
)
from .result import ExhaustiveResult
from .host import (
                     DEFAULT_TILE,
                     MAX_EXHAUSTIVE_BUCKET,
                     MAX_TABLE_BYTES,
                     MAX_TILE,
                     OBJECTIVES,
                     exhaustive,
)
from .search import (
                     INCUMBENT_ROWS,
                     INCUMBENT_SLACK,
                     exhaustive_program,
                     incumbent_floor,
                     prove,
)

__all__ = [
                     "DEFAULT_TILE",
                     "INCUMBENT_ROWS",
                     "INCUMBENT_SLACK",
                     "MAX_EXHAUSTIVE_BUCKET",
                     "MAX_TABLE_BYTES",
                     "MAX_TILE",
                     "OBJECTIVES",
                     "WARM_REACH",
                     "ExhaustiveResult",
                     "exhaustive",
                     "exhaustive_batch",
                     "exhaustive_batch_program",
                     "exhaustive_program",
                     "incumbent_floor",
                     "prove",
                     "warm_incumbents",
]
