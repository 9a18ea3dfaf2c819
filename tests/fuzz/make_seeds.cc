// Writes the seed corpus of both fuzz targets (tests/fuzz/corpus/): valid
// inputs and one of each kind of bad input from docs/robustness.md, all
// small. Run by hand after changing the formats:
//   relight_fuzz_seeds tests/fuzz/corpus/relight_fuzz_upload tests/fuzz/corpus/relight_fuzz_request
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>

#include "tests/fuzz/fuzz_support.h"

namespace relight::fuzz {
namespace {

using Messages = std::vector<v1::UploadSceneRequest>;

void Write(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::ofstream(dir + "/" + name, std::ios::binary) << bytes;
}

std::string Frame(const Messages& m) {
  std::vector<std::string> records;
  for (const v1::UploadSceneRequest& r : m) records.push_back(r.SerializeAsString());
  return FrameRecords(records);
}

Messages Box(const std::function<void(Messages&)>& edit) {
  Messages m = BoxUpload(0.5f);
  edit(m);
  return m;
}

void UploadSeeds(const std::string& dir) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  Write(dir, "box", Frame(BoxUpload(0.5f)));
  Write(dir, "box-fine", Frame(BoxUpload(0.1f)));
  Write(dir, "box-target-patches", Frame(Box([](Messages& m) {
          m[0].mutable_header()->mutable_meshing()->set_target_patches(100);
        })));
  Write(dir, "box-two-chunks", Frame(Box([](Messages& m) {
          v1::UploadSceneRequest faces = m[1];
          m[1].mutable_chunk()->clear_faces();
          faces.mutable_chunk()->clear_vertices();
          faces.mutable_chunk()->set_sequence(1);
          m.push_back(faces);
        })));
  Write(dir, "triangle", Frame(Box([](Messages& m) {
          v1::SceneChunk* c = m[1].mutable_chunk();
          c->mutable_faces()->Truncate(5);
          c->set_faces(4, 0xFFFFFFFFu);
          m[0].mutable_header()->set_num_faces(1);
          m[0].mutable_header()->set_total_bytes(96 + 20);
        })));
  Write(dir, "nan-vertex",
        Frame(Box([&](Messages& m) { m[1].mutable_chunk()->set_vertices(4, nan); })));
  Write(dir, "reflectance-one", Frame(Box([](Messages& m) {
          m[0].mutable_header()->mutable_surfaces(2)->mutable_reflectance()->set_g(1.0f);
        })));
  Write(dir, "vertex-out-of-range",
        Frame(Box([](Messages& m) { m[1].mutable_chunk()->set_faces(7, 99); })));
  Write(dir, "chunks-out-of-order",
        Frame(Box([](Messages& m) { m[1].mutable_chunk()->set_sequence(1); })));
  Write(dir, "huge-declared", Frame(Box([](Messages& m) {
          m[0].mutable_header()->set_num_vertices(uint64_t{1} << 40);
          m.resize(1);
        })));
  Write(dir, "bytes-mismatch",
        Frame(Box([](Messages& m) { m[0].mutable_header()->set_total_bytes(4); })));
  Write(dir, "header-only", Frame(Box([](Messages& m) { m.resize(1); })));
  Write(dir, "garbage", std::string("\x04\x00\x0f\xff\xff\xff", 6));
}

v1::RelightRequest Base() {
  v1::RelightRequest r;
  r.set_scene_id("fuzz-box");
  r.set_request_id(1);
  return r;
}

void RequestSeeds(const std::string& dir) {
  const int n = FuzzServedScene().num_patches();
  v1::RelightRequest dense = Base();
  for (int k = 0; k < 3 * n; ++k) dense.mutable_dense()->add_rgb(k % 7 == 0 ? 1.0f : 0.0f);
  Write(dir, "dense", dense.SerializeAsString());
  dense.set_encoding(v1::FLOAT_LE_BYTES);
  dense.set_per_vertex(true);
  dense.add_patch_subset(3);
  dense.add_patch_subset(0);
  Write(dir, "dense-le-subset-vertex", dense.SerializeAsString());
  v1::RelightRequest short_dense = Base();
  short_dense.mutable_dense()->add_rgb(1);
  Write(dir, "dense-short", short_dense.SerializeAsString());
  v1::RelightRequest sparse = Base();
  for (uint32_t p : {0u, 5u, 23u}) {
    sparse.mutable_sparse()->add_patches(p);
    for (int c = 0; c < 3; ++c) sparse.mutable_sparse()->add_rgb(2.0f);
  }
  Write(dir, "sparse", sparse.SerializeAsString());
  sparse.mutable_sparse()->set_patches(1, 24);
  Write(dir, "sparse-out-of-range", sparse.SerializeAsString());
  v1::RelightRequest groups = Base();
  v1::Rgb one;
  one.set_r(1);
  one.set_g(0.5f);
  one.set_b(0.25f);
  (*groups.mutable_groups()->mutable_scales())["ceiling"] = one;
  (*groups.mutable_groups()->mutable_scales())["front"] = one;
  Write(dir, "groups", groups.SerializeAsString());
  (*groups.mutable_groups()->mutable_surface_overrides())["floor"] = one;
  Write(dir, "groups-override", groups.SerializeAsString());
  (*groups.mutable_groups()->mutable_scales())["nope"] = one;
  Write(dir, "groups-unknown", groups.SerializeAsString());
  Write(dir, "no-emission", Base().SerializeAsString());
  v1::RelightRequest own = Base();
  own.mutable_own();
  Write(dir, "own", own.SerializeAsString());
}

}  // namespace
}  // namespace relight::fuzz

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s UPLOAD_CORPUS_DIR REQUEST_CORPUS_DIR\n", argv[0]);
    return 2;
  }
  relight::fuzz::UploadSeeds(argv[1]);
  relight::fuzz::RequestSeeds(argv[2]);
  return 0;
}
