"""The compiled hot loop: the cost of candidate axis pairs, one at a time or in batches.

One job a module: :mod:`._common` holds the compiled primitives both cost kernels use (flags,
the arctangent, a candidate's frames and the entries of ``Rj(k)``, the location sums and solve),
:mod:`.anatomy` the anatomy and reconstruction costs and their batch entry point, :mod:`.robust`
the robust cost, :mod:`.simplex` the compiled Nelder–Mead loop, and :mod:`.objectives` the
Python side (the objectives the searches call, the cost terms of one candidate, the warm-up).
This package exports what the rest of cmcfit uses (``__all__``).

Everything a search evaluates thousands of times lives here, compiled with numba and cached on
disk in cmcfit's versioned cache directory (:mod:`cmcfit.fitting.warmup`: the set-up compiles
them with ``cmcfit warmup``, so a command only loads them). The plain numpy implementation in
:mod:`cmcfit.fitting.costs` is the reference these kernels are tested against (to 1e-9): the
anatomy cost and the two reconstruction costs (:func:`candidate_cost`) and, at the end of this
module, the robust anatomy cost (:func:`robust_candidate_cost`, docs/robust.md).

The anatomy kernel walks the samples once (:func:`_fused_pass`), in blocks of 128 whose rows of
``Rm`` and angles stay in the L1 cache. Per block, a vectorised loop forms the five entries of
``Rj(k)`` it needs from ``v = Rm zt`` and ``w = zh^T Rm`` (33 multiply-adds a sample,
:func:`rj_entries`), θ2 (a branch-free Cephes-style ``atan2`` in two divisions,
:func:`atan2_fast`), sin/cos θ1 without an arctangent, and for θ1 and θ3 only a pseudo-angle
(:func:`_psi`: one division, monotone in the angle, so that binning and extremes need no
arctangent; :func:`_block_psi`); a second loop sums the u1-weighted terms of the location least
squares, with b(k) = −sin θ1 xh + cos θ1 yh formed per sample (Σ b, Σ b^T Rm, Σ b · Σ_i p̃i), and
θ2 (:func:`block_sums`); a third the squared deviations of θ2 from the block's mean, merged into
the running sum by Chan, Golub and LeVeque's update (as sound as two passes); a scalar loop keeps
the extremes of 144 equal cells of each pseudo-angle (at most 3.2° of angle wide) and of θ2
(:func:`_bin_block`). Only the cells' extremes become angles (:func:`_psi_to_angle`), and the
shortest arcs follow from them. Below 175° an arc is also the mode-centred range (the mode, a 5°
bin centre, lies within 2.5° of the data, so the cut at mode ± 180° misses them), and so the
literal cost needs no mode; a candidate with a wider arc takes a second pass that bins the
pseudo-angles into the 2.5° half-bins of the published 5° histogram (:func:`_half_bins`: a
table of boundaries, :func:`_psi_half_bin`), from which the mode, the mode-centred ranges and the
arcs follow exactly (about a tenth of random candidates over the tilt disc, almost none near an
anatomical answer). The sums are reduced to a 4 × 4 solve; the 2-DOF model's sums take a second
pass, since they need θ2's mean (:func:`_two_dof_sums`). On a 4395-sample phantom repetition, one
thread, an evaluation takes 63.7 µs against 82.8 µs for the kernel of commit 7d21abc (0.77×;
minimum of 7 interleaved batches of 3000 random candidates over the admissible set in one
process, CPU time, medians 65.4 and 87.2 µs, on a 2-core machine under a load of 8: ``python
benchmarks/bench_kernels.py``; ``benchmarks/profile_kernel.py`` times the loops), and a default
search per repetition 0.48 s against 0.67 s. The angle loop is bound by its floating-point work,
the binning loop, scalar, by its loads and stores. The costs differ from those of commit 7d21abc
in their last bits (1e-13 relative), far inside the reproducibility contract's tolerances.

Compiling: a kernel that calls another links a copy of the callee's machine code and optimises and
generates it again, so the cost kernels are compiled into few entry points. The anatomy cost is
compiled into :func:`candidate_cost` and :func:`batch_tilt_costs` (:func:`cost_terms`,
:func:`batch_costs` and the Nelder–Mead loop :func:`nelder_mead_tilt` all call the latter), the
robust cost into :func:`robust_candidate_cost` and :func:`batch_robust_tilt_costs`; helpers with
one caller
are inlined by numba rather than compiled apart; no kernel uses numba's BLAS products, ``lstsq``
or an array assigned to a slice (each compiles numba's wrappers, or its message formatting, into
every kernel that calls it); and no constant is passed as a literal (see ``JIT``). On a cold
cache and a machine with two cores or more, :func:`compile_all` leaves the robust cost's entry
points to a second process (``CMCFIT_COMPILE_PROCESSES=1`` keeps it to one), which compiles them
into the same cache while this one compiles the anatomy cost's, then loads them. A cold ``cmcfit
warmup`` takes 25.1 and 26.2 s against 74.8 and 69.4 s for commit 7d21abc on a 2-core machine
with no other load, alternately on empty caches (0.36×; CPU time 51.4 against 74.0 s, 0.69×:
``python benchmarks/bench_warmup.py --rounds 2``); a machine busy with other jobs gains less
from the second process, down to the CPU time's ratio.

The data are laid out structure-of-arrays: ``Rs`` is ``Rm`` as (9, N) with row ``3 i + j`` holding
``Rm[:, i, j]``; ``Ps`` is the centred ``Σ_i pmi(k)`` as (3, N).
"""

from __future__ import annotations

from cmcfit.fitting.kernel_cache import install_cache_locator

# before the first @njit: the kernels cache in cmcfit's versioned cache directory
install_cache_locator()

from ._common import atan2_fast, frame_from_z
from .anatomy import KERNEL_FIELDS, METHOD_CODES, batch_tilt_costs, candidate_cost
from .objectives import (
    COMPILE_PROCESSES_ENV,
    RobustTiltKernel,
    TiltObjective,
    batch_costs,
    compile_all,
    compile_entries,
    cost_terms,
    costs_of,
    ensure_compiled,
    motion_arrays,
    robust_cost_terms,
)
from .robust import (
    ROBUST_FIELDS,
    batch_robust_tilt_costs,
    robust_candidate_cost,
    robust_scratch,
)
from .simplex import SimplexResult, nelder_mead_tilt

__all__ = [
    "COMPILE_PROCESSES_ENV",
    "KERNEL_FIELDS",
    "METHOD_CODES",
    "ROBUST_FIELDS",
    "RobustTiltKernel",
    "SimplexResult",
    "TiltObjective",
    "atan2_fast",
    "batch_costs",
    "batch_robust_tilt_costs",
    "batch_tilt_costs",
    "candidate_cost",
    "compile_all",
    "compile_entries",
    "cost_terms",
    "costs_of",
    "ensure_compiled",
    "frame_from_z",
    "motion_arrays",
    "nelder_mead_tilt",
    "robust_candidate_cost",
    "robust_cost_terms",
    "robust_scratch",
]
