// Thin typed wrappers over CBLAS and LAPACKE (OpenBLAS underneath), so the
// engine's numeric code is written once for float and double.
// Column-major throughout; every call is a direct forward. Internal header of
// the engine: nothing outside server/engine includes it.
#pragma once

#include <cblas.h>
#include <lapacke.h>

#include <string>

namespace relight::engine::blas {

inline CBLAS_UPLO Uplo(char u) { return u == 'L' ? CblasLower : CblasUpper; }
inline CBLAS_TRANSPOSE Trans(char t) { return t == 'T' ? CblasTrans : CblasNoTrans; }

template <typename T>
struct Ops;

template <>
struct Ops<float> {
  static void trsv(char uplo, char trans, int n, const float* a, int lda, float* x) {
    cblas_strsv(CblasColMajor, Uplo(uplo), Trans(trans), CblasNonUnit, n, a, lda, x, 1);
  }
  static void gemv(char trans, int m, int n, float alpha, const float* a, int lda, const float* x,
                   float beta, float* y) {
    cblas_sgemv(CblasColMajor, Trans(trans), m, n, alpha, a, lda, x, 1, beta, y, 1);
  }
  static void trsm_left(char uplo, char trans, int m, int n, const float* a, int lda, float* b,
                        int ldb) {
    cblas_strsm(CblasColMajor, CblasLeft, Uplo(uplo), Trans(trans), CblasNonUnit, m, n, 1.0f, a,
                lda, b, ldb);
  }
  static void trsm_right(char uplo, char trans, int m, int n, const float* a, int lda, float* b,
                         int ldb) {
    cblas_strsm(CblasColMajor, CblasRight, Uplo(uplo), Trans(trans), CblasNonUnit, m, n, 1.0f, a,
                lda, b, ldb);
  }
  static void syrk(char uplo, char trans, int n, int k, float alpha, const float* a, int lda,
                   float beta, float* c, int ldc) {
    cblas_ssyrk(CblasColMajor, Uplo(uplo), Trans(trans), n, k, alpha, a, lda, beta, c, ldc);
  }
  static void gemm(char ta, char tb, int m, int n, int k, float alpha, const float* a, int lda,
                   const float* b, int ldb, float beta, float* c, int ldc) {
    cblas_sgemm(CblasColMajor, Trans(ta), Trans(tb), m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  }
  // LAPACK ?potrf; returns INFO (0 = success, k > 0 = minor k not positive).
  static int potrf(char uplo, int n, float* a, int lda) {
    return LAPACKE_spotrf_work(LAPACK_COL_MAJOR, uplo, n, a, lda);
  }
};

template <>
struct Ops<double> {
  static void trsv(char uplo, char trans, int n, const double* a, int lda, double* x) {
    cblas_dtrsv(CblasColMajor, Uplo(uplo), Trans(trans), CblasNonUnit, n, a, lda, x, 1);
  }
  static void gemv(char trans, int m, int n, double alpha, const double* a, int lda,
                   const double* x, double beta, double* y) {
    cblas_dgemv(CblasColMajor, Trans(trans), m, n, alpha, a, lda, x, 1, beta, y, 1);
  }
  static void trsm_left(char uplo, char trans, int m, int n, const double* a, int lda, double* b,
                        int ldb) {
    cblas_dtrsm(CblasColMajor, CblasLeft, Uplo(uplo), Trans(trans), CblasNonUnit, m, n, 1.0, a, lda,
                b, ldb);
  }
  static void trsm_right(char uplo, char trans, int m, int n, const double* a, int lda, double* b,
                         int ldb) {
    cblas_dtrsm(CblasColMajor, CblasRight, Uplo(uplo), Trans(trans), CblasNonUnit, m, n, 1.0, a,
                lda, b, ldb);
  }
  static void syrk(char uplo, char trans, int n, int k, double alpha, const double* a, int lda,
                   double beta, double* c, int ldc) {
    cblas_dsyrk(CblasColMajor, Uplo(uplo), Trans(trans), n, k, alpha, a, lda, beta, c, ldc);
  }
  static void gemm(char ta, char tb, int m, int n, int k, double alpha, const double* a, int lda,
                   const double* b, int ldb, double beta, double* c, int ldc) {
    cblas_dgemm(CblasColMajor, Trans(ta), Trans(tb), m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  }
  static int potrf(char uplo, int n, double* a, int lda) {
    return LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, uplo, n, a, lda);
  }
};

}  // namespace relight::engine::blas
