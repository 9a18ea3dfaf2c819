// The ScaLAPACK and BLACS routines relight-mpi calls. Debian's
// libscalapack-openmpi ships no C header for the Fortran routines, so the
// prototypes are declared here: Fortran calling convention (every argument
// by pointer, a trailing underscore, hidden string lengths omitted, which
// the reference routines never read for one-character options), 32-bit
// INTEGER. The Cblacs_* entry points are BLACS's own C interface. Reference:
// the ScaLAPACK Users' Guide (netlib.org/scalapack/slug), "Array
// Descriptors" and the routines' leading comments.
#pragma once

#include <mpi.h>

extern "C" {

// BLACS.
void Cblacs_pinfo(int* mypnum, int* nprocs);
int Csys2blacs_handle(MPI_Comm comm);
void Cfree_blacs_system_handle(int handle);
void Cblacs_gridinit(int* context, const char* order, int nprow, int npcol);
void Cblacs_gridinfo(int context, int* nprow, int* npcol, int* myrow, int* mycol);
void Cblacs_gridexit(int context);

// Tools: the number of rows or columns of a distributed matrix a process
// owns (NUMROC) and the 9-integer array descriptor (DESCINIT).
int numroc_(const int* n, const int* nb, const int* iproc, const int* isrcproc, const int* nprocs);
void descinit_(int* desc, const int* m, const int* n, const int* mb, const int* nb,
               const int* irsrc, const int* icsrc, const int* ictxt, const int* lld, int* info);

// Cholesky factorization of a distributed SPD matrix and the solve with it.
// INFO: 0 success; < 0 argument -INFO illegal; > 0 the leading minor of that
// order is not positive definite.
void pspotrf_(const char* uplo, const int* n, float* a, const int* ia, const int* ja,
              const int* desca, int* info);
void pdpotrf_(const char* uplo, const int* n, double* a, const int* ia, const int* ja,
              const int* desca, int* info);
void pspotrs_(const char* uplo, const int* n, const int* nrhs, const float* a, const int* ia,
              const int* ja, const int* desca, float* b, const int* ib, const int* jb,
              const int* descb, int* info);
void pdpotrs_(const char* uplo, const int* n, const int* nrhs, const double* a, const int* ia,
              const int* ja, const int* desca, double* b, const int* ib, const int* jb,
              const int* descb, int* info);

}  // extern "C"

namespace relight::mpi {

// ?potrf / ?potrs by scalar type.
template <typename T>
struct Pblas;
template <>
struct Pblas<float> {
  static constexpr auto potrf = pspotrf_;
  static constexpr auto potrs = pspotrs_;
};
template <>
struct Pblas<double> {
  static constexpr auto potrf = pdpotrf_;
  static constexpr auto potrs = pdpotrs_;
};

}  // namespace relight::mpi
