// Internal to server/record/: the layout storage itself gave factor halves
// before schema 4 (docs/storage.md, "Legacy factor layout"), which the codec
// still reads so that no cached factor is lost by the upgrade. Factor halves
// of that layout carry FactorSummary::format_version kLegacyFactorFormat
// (set by the schema 4 migration); their "factor/meta" stream is a binary
// record of format 1 (schema 2) or 2 (schema 3), their "responses" stream a
// binary list.
//
// The two formats differ only in what the per-stream checksum fields hold
// (1: the XXH3-64 of each whole array; 2: the stream checksum). Storage now
// verifies every stream against its manifest, so the reader ignores those
// fields; sizes and the record's own trailer are still checked.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::record::legacy {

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

// Serializes `meta` as format 2 (format_version is ignored). Only tests
// write this layout now, to build the files older binaries left behind.
std::string EncodeFactorMeta(const FactorMeta& meta);

// Parses a record of format `version`. Errors: DATA_LOSS if the magic, the
// trailing checksum or a length is wrong; UNIMPLEMENTED if the record has
// another format version (callers treat that as a cache miss).
StatusOr<FactorMeta> DecodeFactorMeta(std::string_view bytes,
                                      uint32_t version = kFactorFormatVersion);

// The "responses" stream: u32 count, then per response u32 name length, the
// name, u64 float count (n x 3), the floats. DecodeResponses: DATA_LOSS if
// malformed or a response does not have num_patches * 3 floats.
struct Response {
  std::string name;
  std::vector<float> radiosity;
};
std::string EncodeResponses(const std::vector<Response>& responses);
StatusOr<std::vector<Response>> DecodeResponses(std::string_view bytes, int num_patches);

// Names of the large streams of factor k: "factor/<k>/rfp", ".../coupling"
// (the current format keeps them).
std::string RfpRole(int k);
std::string CouplingRole(int k);
inline constexpr std::string_view kMetaRole = "factor/meta";
inline constexpr std::string_view kResponsesRole = "responses";

}  // namespace relight::record::legacy
