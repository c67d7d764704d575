"""The fused multiply-add of numba kernels that reproduce OpenBLAS's arithmetic bit for bit.

OpenBLAS's kernels for small products on this family of CPUs (Haswell and later) accumulate
with fused multiply-adds: ``a b + c`` rounded once, not twice. A kernel that must give numpy's
bits for a product numpy hands to BLAS therefore sums with `fma` in the kernel's order
(`ballcatch.control.plate_kernels`, `ballcatch.estimation.ekf_kernels`, `ballcatch.kernels`,
`ballcatch.perception.stereo_kernels`; each one's tests hold it to its numpy form).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a b + c rounded once (LLVM's fused multiply-add), as BLAS's kernels compute it."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen
