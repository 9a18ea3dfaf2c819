// Kernels for triangular solves with a few right-hand sides (2..32), in
// float: the shape of a batch of concurrent relight requests.
//
// OpenBLAS 0.3.21's ?gemm/?trsm with 2-15 columns run their edge kernels at
// near single-core speed and pack the big operand first, so a large factor
// takes several times longer for 8 columns than for one column through ?gemv
// (docs/performance.md, "Small batches"). These kernels stream the factor once per call
// without packing and keep the right-hand sides in registers: y -= M x as
// column sweeps (8 columns x 16 rows x 4 right-hand sides per step), y -= M^T
// x as dot products (4 columns x 2 right-hand sides). AVX2 + FMA, chosen at
// run time; HasMultiRhsKernels() is false on CPUs without them, and callers
// then keep the BLAS path.
//
// Thread-safety: pure functions of their arguments; one call runs on the
// calling thread only (callers split right-hand sides across threads).
#pragma once

namespace relight::engine {

bool HasMultiRhsKernels();

// y -= op(M) x: M is rows x cols, column-major with leading dimension ld;
// op(M) = M (trans 'N'; x has cols rows, y has rows) or M^T ('T'; x has rows
// rows, y has cols). x and y hold nrhs columns with leading dimension ldx.
// REQUIRES: HasMultiRhsKernels().
void MultiRhsUpdate(char trans, int rows, int cols, const float* m, int ld, const float* x,
                    float* y, int nrhs, int ldx);

// In-place op(A) X = B for a small order-n triangle (uplo: the stored
// triangle of a, column-major, leading dimension ld; trans: op(A) = A^T).
// Plain vectorized loops: callers keep n small (the recursive solve's
// leaves). REQUIRES: HasMultiRhsKernels().
void MultiRhsTriangularLeaf(char uplo, char trans, int n, const float* a, int ld, float* x,
                            int nrhs, int ldx);

}  // namespace relight::engine
