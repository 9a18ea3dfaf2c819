// Internal to storage/: the factor metadata record ("factor/meta" stream), its
// binary layout (docs/storage.md, "Factor blob layout") and its version.
//
// The large arrays of each channel factor (the RFP Cholesky array and the
// passive coupling) are separate streams so a read can land them straight in
// their HugeBuffers; the metadata record holds everything else plus each
// large stream's size and stream checksum, so a stream cannot be swapped or
// truncated without the read noticing.
//
// Format versions: 1 (schema 2) held the XXH3-64 of each whole array; 2
// (schema 3) holds the stream checksum (chunked_stream.h: XXH3-64 of the
// chunks' checksums). The layout is the same; the schema 2 -> 3 migration
// rewrites version 1 records.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::storage::internal {

inline constexpr char kFactorMagic[8] = {'R', 'L', 'F', 'A', 'C', 'T', 'O', 'R'};
inline constexpr uint32_t kFactorFormatVersion = 2;
inline constexpr uint32_t kLayoutRfpTransrNUploL =
    1;  // LAPACK RFP, TRANSR='N', UPLO='L', factored L
inline constexpr uint32_t kScalarFloat32 = 1;
inline constexpr uint32_t kScalarFloat64 = 2;

struct FactorMetaEntry {
  int32_t n = 0;  // active patches = order of the factor
  int32_t num_passive = 0;
  uint32_t layout = 0;
  uint32_t channel_mask = 0;             // bit c set: channel c uses this factor
  uint64_t rfp_bytes = 0, rfp_xxh3 = 0;  // size and stream checksum of RfpRole(k)
  uint64_t coupling_bytes = 0, coupling_xxh3 = 0;
  std::vector<int32_t> active, passive;
  std::string sqrt_d_bytes;  // n scalars of the factor's type, raw
};

struct FactorMeta {
  uint32_t format_version = 0;
  uint32_t scalar = 0;  // kScalarFloat32 / kScalarFloat64
  int32_t num_patches = 0;
  engine::AssemblyReport report;  // factor_active_patches is not stored
  std::vector<FactorMetaEntry> factors;
};

// Serializes `meta` (format_version is written as kFactorFormatVersion).
std::string EncodeFactorMeta(const FactorMeta& meta);

// Parses a record of format `version` (only the schema migration asks for an
// older one). Errors: DATA_LOSS if the magic, the trailing checksum or a
// length is wrong; UNIMPLEMENTED if the record has another format version
// (callers treat that as a cache miss).
StatusOr<FactorMeta> DecodeFactorMeta(std::string_view bytes,
                                      uint32_t version = kFactorFormatVersion);

// Names of the large streams of factor k: "factor/<k>/rfp", ".../coupling".
std::string RfpRole(int k);
std::string CouplingRole(int k);
inline constexpr std::string_view kMetaRole = "factor/meta";
inline constexpr std::string_view kResponsesRole = "responses";
inline constexpr std::string_view kSceneRole = "scene";
inline constexpr std::string_view kPatchesRole = "patches";

}  // namespace relight::storage::internal
