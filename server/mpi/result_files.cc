#include "server/mpi/result_files.h"

#include <xxhash.h>

#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <type_traits>

namespace relight::mpi {
namespace {

StatusOr<std::string> ReadWhole(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot open " + path);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return DataLossError("cannot read " + path);
  return bytes;
}

Status CheckFile(const std::string& path, const std::string& bytes, uint64_t size, uint64_t hash) {
  if (bytes.size() != size) {
    return DataLossError(path + " has " + std::to_string(bytes.size()) +
                         " bytes, the manifest says " + std::to_string(size));
  }
  if (Checksum(bytes.data(), bytes.size()) != hash) {
    return DataLossError(path + ": checksum does not match the manifest");
  }
  return OkStatus();
}

}  // namespace

uint64_t Checksum(const void* data, std::size_t size) { return XXH64(data, size, 0); }

std::string MpiResult::ToString() const {
  std::ostringstream out;
  out << num_patches << " patches, " << engine::ScalarName(scalar) << ", " << num_factors
      << " factor(s) on a " << nprow << " x " << npcol << " grid (blocks of " << block_size << "), "
      << group_names.size() << " group response(s); form factors " << form_factors_s
      << " s, assembly " << assembly_s << " s, factorization " << factor_s << " s ("
      << factor_gflops << " GFLOP/s), solves " << solve_s << " s, writing " << write_s << " s";
  return out.str();
}

std::string ManifestText(const MpiResult& r) {
  std::ostringstream out;
  out.precision(17);
  out << kManifestMagic << '\n';
  out << "num_patches " << r.num_patches << '\n';
  out << "scalar " << engine::ScalarName(r.scalar) << '\n';
  out << "block_size " << r.block_size << '\n';
  out << "grid " << r.nprow << ' ' << r.npcol << '\n';
  out << "num_factors " << r.num_factors << '\n';
  out << "channel_factor";
  for (int k : r.channel_factor) out << ' ' << k;
  out << '\n';
  for (std::size_t k = 0; k < r.factor_active.size(); ++k)
    out << "factor_active " << k << ' ' << r.factor_active[k] << '\n';
  for (const FactorFile& f : r.factor_files) {
    char hash[17];
    std::snprintf(hash, sizeof(hash), "%016" PRIx64, f.xxh64);
    out << "factor_file " << f.factor << ' ' << f.rank << ' ' << f.prow << ' ' << f.pcol << ' '
        << f.local_rows << ' ' << f.local_cols << ' ' << f.bytes << ' ' << hash << ' ' << f.name
        << '\n';
  }
  for (const std::string& g : r.group_names) out << "group " << g << '\n';
  char hash[17];
  std::snprintf(hash, sizeof(hash), "%016" PRIx64, r.responses_xxh64);
  out << "responses " << r.responses_bytes << ' ' << hash << '\n';
  out << "timing form_factors_s " << r.form_factors_s << " assembly_s " << r.assembly_s
      << " factor_s " << r.factor_s << " solve_s " << r.solve_s << " write_s " << r.write_s
      << " factor_gflops " << r.factor_gflops << '\n';
  return out.str();
}

StatusOr<MpiResult> ReadManifest(const std::string& dir) {
  const std::string path = dir + "/" + kManifestName;
  RELIGHT_ASSIGN_OR_RETURN(std::string text, ReadWhole(path));
  std::istringstream lines(text);
  std::string line;
  int number = 0;
  auto bad = [&](const std::string& what) {
    return DataLossError(path + ":" + std::to_string(number) + ": " + what);
  };
  MpiResult r;
  bool have_responses = false;
  while (std::getline(lines, line)) {
    ++number;
    if (number == 1) {
      if (line != kManifestMagic) return bad("not a relight-mpi result of this version");
      continue;
    }
    std::istringstream in(line);
    std::string key;
    in >> key;
    bool ok = true;
    if (key == "num_patches") {
      ok = static_cast<bool>(in >> r.num_patches) && r.num_patches >= 0;
    } else if (key == "scalar") {
      std::string s;
      in >> s;
      ok = s == "float" || s == "double";
      r.scalar = s == "double" ? engine::Scalar::kDouble : engine::Scalar::kFloat;
    } else if (key == "block_size") {
      ok = static_cast<bool>(in >> r.block_size) && r.block_size > 0;
    } else if (key == "grid") {
      ok = static_cast<bool>(in >> r.nprow >> r.npcol) && r.nprow > 0 && r.npcol > 0;
    } else if (key == "num_factors") {
      ok = static_cast<bool>(in >> r.num_factors) && r.num_factors >= 1 &&
           r.num_factors <= engine::kNumChannels;
    } else if (key == "channel_factor") {
      for (int& k : r.channel_factor) ok = ok && static_cast<bool>(in >> k);
    } else if (key == "factor_active") {
      int k = 0, active = 0;
      ok = static_cast<bool>(in >> k >> active) && k == static_cast<int>(r.factor_active.size());
      r.factor_active.push_back(active);
    } else if (key == "factor_file") {
      FactorFile f;
      std::string hash;
      ok = static_cast<bool>(in >> f.factor >> f.rank >> f.prow >> f.pcol >> f.local_rows >>
                             f.local_cols >> f.bytes >> hash >> f.name);
      f.xxh64 = ok ? std::strtoull(hash.c_str(), nullptr, 16) : 0;
      ok = ok && f.name.find('/') == std::string::npos;
      r.factor_files.push_back(f);
    } else if (key == "group") {
      std::string name;
      std::getline(in >> std::ws, name);
      ok = !name.empty();
      r.group_names.push_back(name);
    } else if (key == "responses") {
      std::string hash;
      ok = static_cast<bool>(in >> r.responses_bytes >> hash);
      r.responses_xxh64 = ok ? std::strtoull(hash.c_str(), nullptr, 16) : 0;
      have_responses = ok;
    } else if (key == "timing") {
      std::string name;
      double v = 0;
      while (in >> name >> v) {
        if (name == "form_factors_s") r.form_factors_s = v;
        if (name == "assembly_s") r.assembly_s = v;
        if (name == "factor_s") r.factor_s = v;
        if (name == "solve_s") r.solve_s = v;
        if (name == "write_s") r.write_s = v;
        if (name == "factor_gflops") r.factor_gflops = v;
      }
    } else {
      return bad("unknown key '" + key + "'");
    }
    if (!ok) return bad("malformed '" + key + "' line");
  }
  if (number == 0) return bad("empty");
  if (!have_responses) return bad("no responses line");
  if (static_cast<int>(r.factor_active.size()) != r.num_factors)
    return bad("factor_active lines do not match num_factors");
  for (int k : r.channel_factor) {
    if (k < 0 || k >= r.num_factors) return bad("channel_factor out of range");
  }
  const int ranks = r.nprow * r.npcol;
  if (static_cast<int>(r.factor_files.size()) != ranks * r.num_factors)
    return bad("expected " + std::to_string(ranks * r.num_factors) + " factor files");
  const std::size_t scalar_bytes = r.scalar == engine::Scalar::kFloat ? 4 : 8;
  for (const FactorFile& f : r.factor_files) {
    if (f.factor < 0 || f.factor >= r.num_factors || f.prow < 0 || f.prow >= r.nprow ||
        f.pcol < 0 || f.pcol >= r.npcol || f.local_rows < 0 || f.local_cols < 0 ||
        f.bytes != static_cast<uint64_t>(f.local_rows * f.local_cols) * scalar_bytes) {
      return bad("factor file " + f.name + " is inconsistent");
    }
  }
  const uint64_t expected = static_cast<uint64_t>(r.group_names.size()) *
                            static_cast<uint64_t>(r.num_patches) * 3 * sizeof(float);
  if (r.responses_bytes != expected) return bad("responses size does not match the groups");
  return r;
}

StatusOr<std::vector<std::vector<float>>> ReadResponses(const std::string& dir,
                                                        const MpiResult& r) {
  const std::string path = dir + "/" + kResponsesName;
  RELIGHT_ASSIGN_OR_RETURN(std::string bytes, ReadWhole(path));
  RELIGHT_RETURN_IF_ERROR(CheckFile(path, bytes, r.responses_bytes, r.responses_xxh64));
  const std::size_t stride = static_cast<std::size_t>(r.num_patches) * 3;
  std::vector<std::vector<float>> out(r.group_names.size(), std::vector<float>(stride));
  for (std::size_t g = 0; g < out.size(); ++g) {
    if (stride > 0)
      std::memcpy(out[g].data(), bytes.data() + g * stride * sizeof(float), stride * sizeof(float));
  }
  return out;
}

template <typename T>
StatusOr<std::vector<T>> ReadFactorDense(const std::string& dir, const MpiResult& r, int k) {
  if ((r.scalar == engine::Scalar::kFloat) != std::is_same_v<T, float>) {
    return InvalidArgumentError("the factors are " + std::string(engine::ScalarName(r.scalar)));
  }
  const std::size_t n = static_cast<std::size_t>(r.num_patches);
  std::vector<T> dense(n * n, T(0));
  for (const FactorFile& f : r.factor_files) {
    if (f.factor != k) continue;
    const std::string path = dir + "/" + f.name;
    RELIGHT_ASSIGN_OR_RETURN(std::string bytes, ReadWhole(path));
    RELIGHT_RETURN_IF_ERROR(CheckFile(path, bytes, f.bytes, f.xxh64));
    for (int64_t lj = 0; lj < f.local_cols; ++lj) {
      const int64_t j = BlockCyclicGlobal(lj, r.block_size, f.pcol, r.npcol);
      for (int64_t li = 0; li < f.local_rows; ++li) {
        const int64_t i = BlockCyclicGlobal(li, r.block_size, f.prow, r.nprow);
        if (i < j) continue;
        if (i >= r.num_patches || j >= r.num_patches) {
          return DataLossError(path + ": local entry outside the matrix");
        }
        T v;
        std::memcpy(&v, bytes.data() + (li + lj * f.local_rows) * static_cast<int64_t>(sizeof(T)),
                    sizeof(T));
        dense[static_cast<std::size_t>(i) + static_cast<std::size_t>(j) * n] = v;
      }
    }
  }
  return dense;
}

template StatusOr<std::vector<float>> ReadFactorDense<float>(const std::string&, const MpiResult&,
                                                             int);
template StatusOr<std::vector<double>> ReadFactorDense<double>(const std::string&, const MpiResult&,
                                                               int);

}  // namespace relight::mpi
