// Bad uploads (docs/robustness.md, "Bad input"): every row of the table is
// one case here, run over the in-process channel and over TCP. Each gets its
// documented status and a message naming the element, the server keeps
// serving, and nothing stored or listed changes.
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>

#include "tests/robustness/robustness_fixture.h"

namespace relight::testing {
namespace {

using Messages = std::vector<v1::UploadSceneRequest>;

struct UploadCase {
  std::string name;
  std::function<Messages()> messages;
  grpc::StatusCode code;
  std::vector<std::string> message_contains;
  // gtest prints parameters on failure: the name, not the bytes.
  friend void PrintTo(const UploadCase& c, std::ostream* os) { *os << c.name; }
};

Messages Box(const std::function<void(client::SceneData&)>& edit) {
  client::SceneData s = BoxScene();
  edit(s);
  return UploadMessages(s, BadInputTest::Options());
}

Messages BoxWithOptions(const std::function<void(client::UploadOptions&)>& edit) {
  client::UploadOptions o = BadInputTest::Options();
  edit(o);
  return UploadMessages(BoxScene(), o);
}

// The box with one more face, on four (or three) new vertices.
Messages BoxPlusFace(std::vector<float> corners) {
  return Box([&](client::SceneData& s) {
    const auto first = static_cast<uint32_t>(s.vertices.size() / 3);
    const auto k = static_cast<uint32_t>(corners.size() / 3);
    s.vertices.insert(s.vertices.end(), corners.begin(), corners.end());
    s.faces.insert(s.faces.end(), {0, first, first + 1, first + 2,
                                   k == 4 ? first + 3 : client::SceneData::kTriangle});
  });
}

// The box's one chunk split in two: vertices (sequence a), faces (sequence b).
Messages SplitChunks(uint64_t a, uint64_t b) {
  Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
  v1::UploadSceneRequest faces = m[1];
  m[1].mutable_chunk()->clear_faces();
  m[1].mutable_chunk()->set_sequence(a);
  faces.mutable_chunk()->clear_vertices();
  faces.mutable_chunk()->set_sequence(b);
  m.push_back(faces);
  return m;
}

Messages HeaderOnly(const std::function<void(v1::SceneHeader&)>& edit) {
  Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
  m.resize(1);
  edit(*m[0].mutable_header());
  return m;
}

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr uint64_t k2To40 = uint64_t{1} << 40;
const auto kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
const auto kExhausted = grpc::StatusCode::RESOURCE_EXHAUSTED;

std::vector<UploadCase> Cases() {
  return {
      // --- geometry and materials (engine::ValidateScene) ---
      {"NanCoordinate",
       [] { return Box([](auto& s) { s.vertices[16] = kNaN; }); },
       kInvalid,
       {"vertex 5 (used by face 0 of surface 'floor')", "non-finite coordinates"}},
      {"InfCoordinate",
       [] { return Box([](auto& s) { s.vertices[0] = -kInf; }); },
       kInvalid,
       {"vertex 0", "non-finite coordinates (-inf"}},
      {"ReflectanceOne",
       [] { return Box([](auto& s) { s.surfaces[2].mutable_reflectance()->set_g(1.0f); }); },
       kInvalid,
       {"surface 2 'back': reflectance (0.5, 1, 0.5) is not in [0, 1)"}},
      {"ReflectanceNegative",
       [] { return Box([](auto& s) { s.surfaces[4].mutable_reflectance()->set_r(-0.25f); }); },
       kInvalid,
       {"surface 4 'left': reflectance (-0.25"}},
      {"ReflectanceNaN",
       [] { return Box([](auto& s) { s.surfaces[5].mutable_reflectance()->set_b(kNaN); }); },
       kInvalid,
       {"surface 5 'right': reflectance"}},
      {"EmissionNegative",
       [] { return Box([](auto& s) { s.surfaces[1].mutable_emission()->set_g(-1.0f); }); },
       kInvalid,
       {"surface 1 'ceiling': emission (5, -1, 5)"}},
      {"EmissionInfinite",
       [] { return Box([](auto& s) { s.surfaces[3].mutable_emission()->set_r(kInf); }); },
       kInvalid,
       {"surface 3 'front': emission (inf"}},
      {"DuplicateSurfaceName",
       [] { return Box([](auto& s) { s.surfaces[5].set_name("left"); }); },
       kInvalid,
       {"surface 5 'left': duplicate name"}},
      {"LongSurfaceNames",  // 60 KB of message, cut to what gRPC metadata carries
       [] {
         return Box([](auto& s) {
           for (std::size_t k = 0; k < s.surfaces.size(); ++k) {
             s.surfaces[k].set_name(std::string(10'000, static_cast<char>('a' + k)));
             s.surfaces[k].mutable_reflectance()->set_r(2.0f);
           }
         });
       },
       kInvalid,
       {"invalid scene: 6 problem(s): surface 0 'aaaa", "more bytes cut"}},
      {"EmptySurfaceName",
       [] { return Box([](auto& s) { s.surfaces[0].set_name(""); }); },
       kInvalid,
       {"surface 0 '': empty name"}},
      {"ZeroAreaFace",
       [] {
         return BoxPlusFace({0.2f, 0.5f, 0.5f, 0.4f, 0.5f, 0.5f, 0.6f, 0.5f, 0.5f});
       },
       kInvalid,
       {"face 6 of surface 'floor': degenerate, area 0 m^2"}},
      {"RepeatedVertex",
       [] { return Box([](auto& s) { s.faces[3] = s.faces[2]; }); },
       kInvalid,
       {"face 0 of surface 'floor': vertex 4 repeated"}},
      {"NonPlanarQuad",
       [] {
         return BoxPlusFace(
             {0.2f, 0.5f, 0.2f, 0.8f, 0.5f, 0.2f, 0.8f, 0.6f, 0.8f, 0.2f, 0.5f, 0.8f});
       },
       kInvalid,
       {"face 6 of surface 'floor': quad non-planar"}},
      {"NonConvexQuad",
       [] {
         return BoxPlusFace(
             {0.2f, 0.5f, 0.2f, 0.5f, 0.5f, 0.3f, 0.8f, 0.5f, 0.2f, 0.5f, 0.5f, 0.8f});
       },
       kInvalid,
       {"face 6 of surface 'floor': quad not convex at vertex"}},
      {"VertexIndexOutOfRange",
       [] { return Box([](auto& s) { s.faces[7] = 99; }); },
       kInvalid,
       {"face 1 of surface 'ceiling': vertex index 99 out of range [0, 8)"}},
      {"VertexIndexAboveInt32",
       [] { return Box([](auto& s) { s.faces[9] = 0xFFFFFFFEu; }); },
       kInvalid,
       {"face 1: vertex index 4294967294 out of range (8 vertices)"}},
      {"SurfaceIndexOutOfRange",
       [] { return Box([](auto& s) { s.faces[5] = 6; }); },
       kInvalid,
       {"face 1 of surface index 6 (out of range): no such surface"}},
      {"EmptyScene",
       [] { return UploadMessages(client::SceneData{}, BadInputTest::Options()); },
       kInvalid,
       {"scene: no faces"}},
      {"NoSurfaces",
       [] { return Box([](auto& s) { s.surfaces.clear(); }); },
       kInvalid,
       {"face 0 of surface index 0 (out of range): no such surface"}},
      // --- options ---
      {"MaxEdgeNaN",
       [] { return BoxWithOptions([](auto& o) { o.meshing.set_max_edge_m(kNaN); }); },
       kInvalid,
       {"meshing.max_edge_m = nan must be positive and finite"}},
      {"MaxEdgeNegative",
       [] { return BoxWithOptions([](auto& o) { o.meshing.set_max_edge_m(-1); }); },
       kInvalid,
       {"meshing.max_edge_m = -1"}},
      {"TargetPatchesBelowFaces",
       [] { return BoxWithOptions([](auto& o) { o.meshing.set_target_patches(3); }); },
       kInvalid,
       {"target_patches 3 is below the scene's face count 6"}},
      {"VisibilityGridTooLarge",
       [] { return BoxWithOptions([](auto& o) { o.quality.set_visibility_grid(17); }); },
       kInvalid,
       {"quality.visibility_grid = 17 is not in 1..16"}},
      {"NearPointsTooLarge",
       [] { return BoxWithOptions([](auto& o) { o.quality.set_near_points(9); }); },
       kInvalid,
       {"quality.near_points = 9 is not in 1..8"}},
      {"TooManyPatches",
       [] { return BoxWithOptions([](auto& o) { o.meshing.set_max_edge_m(0.001f); }); },
       kInvalid,
       // The limit is what the job memory budget (85% of this machine's
       // memory by default) holds, so only its explanation is fixed.
       {"mesh: 6000000 patches exceed the limit of ", "job memory budget of", "--job-memory-mb"}},
      // --- counts and bytes against the header ---
      {"CountsDeclaredNotSent",
       [] { return HeaderOnly([](auto&) {}); },
       kInvalid,
       {"upload ended with 0 vertices and 0 faces, header declared 8 and 6"}},
      {"FacesDeclaredNotSent",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         m[1].mutable_chunk()->clear_faces();
         return m;
       },
       kInvalid,
       {"upload ended with 8 vertices and 0 faces, header declared 8 and 6"}},
      {"MoreVerticesThanDeclared",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         for (float x : {0.5f, 0.5f, 0.5f}) m[1].mutable_chunk()->add_vertices(x);
         return m;
       },
       kInvalid,
       {"chunk 0 brings the vertex count to 9, header declared 8"}},
      {"MoreFacesThanDeclared",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         for (uint32_t v : {0u, 0u, 1u, 2u, 3u}) m[1].mutable_chunk()->add_faces(v);
         return m;
       },
       kInvalid,
       {"chunk 0 brings the face count to 7, header declared 6"}},
      {"DeclaredBytesNotCounts",
       [] { return HeaderOnly([](auto& h) { h.set_total_bytes(460); }); },
       kInvalid,
       {"header declares 460 bytes, but 8 vertices and 6 faces are 216 bytes"}},
      {"PartialVertex",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         m[1].mutable_chunk()->add_vertices(1.0f);
         return m;
       },
       kInvalid,
       {"chunk 0 has 25 vertex floats, not a multiple of 3"}},
      {"PartialFace",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         m[1].mutable_chunk()->mutable_faces()->RemoveLast();
         return m;
       },
       kInvalid,
       {"chunk 0 has 29 face values, not a multiple of 5"}},
      // --- message order ---
      {"ChunksOutOfOrder",
       [] { return SplitChunks(1, 0); },
       kInvalid,
       {"chunk 1 is out of order: expected sequence 0"}},
      {"ChunkDuplicated",
       [] { return SplitChunks(0, 0); },
       kInvalid,
       {"chunk 0 is out of order: expected sequence 1"}},
      {"ChunkSequenceGap",
       [] { return SplitChunks(0, 2); },
       kInvalid,
       {"chunk 2 is out of order: expected sequence 1"}},
      {"ChunkBeforeHeader",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         std::swap(m[0], m[1]);
         return m;
       },
       kInvalid,
       {"chunk 0 arrived before the SceneHeader"}},
      {"SecondHeader",
       [] {
         Messages m = UploadMessages(BoxScene(), BadInputTest::Options());
         m.insert(m.begin() + 1, m[0]);
         return m;
       },
       kInvalid,
       {"second SceneHeader in one upload"}},
      {"MessageWithNeither",
       [] { return Messages(1); },
       kInvalid,
       {"upload message 0 has neither header nor chunk"}},
      {"NoMessages", [] { return Messages(); }, kInvalid, {"upload ended without a SceneHeader"}},
      // --- declared sizes above the limits: rejected before any allocation ---
      {"HugeDeclaredVertices",
       [] { return HeaderOnly([](auto& h) { h.set_num_vertices(k2To40); }); },
       kExhausted,
       {"header declares 1099511627776 vertices, limit 1000000"}},
      {"HugeDeclaredFaces",
       [] { return HeaderOnly([](auto& h) { h.set_num_faces(k2To40); }); },
       kExhausted,
       {"header declares 1099511627776 faces, limit 1000000"}},
      {"HugeDeclaredBytes",
       [] { return HeaderOnly([](auto& h) { h.set_total_bytes(k2To40); }); },
       kExhausted,
       {"header declares 1099511627776 bytes, limit 268435456"}},
      {"MaxUint64Counts",
       [] {
         return HeaderOnly([](auto& h) {
           h.set_num_vertices(~uint64_t{0});
           h.set_num_faces(~uint64_t{0});
           h.set_total_bytes(~uint64_t{0});
         });
       },
       kExhausted,
       {"header declares 18446744073709551615 vertices"}},
      {"TooManySurfaces",
       [] {
         return HeaderOnly([](auto& h) {
           for (int k = 0; k < 65'537; ++k) h.add_surfaces()->set_name("s");
         });
       },
       kExhausted,
       {"header has 65543 surfaces, limit 65536"}},
  };
}

uint64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * 4096;
}

class BadUploadTest : public ::testing::TestWithParam<std::tuple<Transport, UploadCase>>,
                      public BadInputTest {
 protected:
  BadUploadTest() : BadInputTest(std::get<0>(GetParam())) {}
};

TEST_P(BadUploadTest, IsRejectedWithItsStatusAndNothingChanges) {
  const UploadCase& c = std::get<1>(GetParam());
  ASSERT_FALSE(ready_id().empty());
  const Messages messages = c.messages();
  const uint64_t rss_before = ResidentBytes();
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status s = RawUpload(fx().client(), messages);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const uint64_t rss_after = ResidentBytes();
  EXPECT_EQ(s.error_code(), c.code) << s.error_message();
  for (const std::string& part : c.message_contains) {
    EXPECT_NE(s.error_message().find(part), std::string::npos)
        << "message \"" << s.error_message() << "\" does not contain \"" << part << "\"";
  }
  if (c.code == grpc::StatusCode::RESOURCE_EXHAUSTED) {
    // Rejected from the header alone: quickly, and without reserving for
    // what was declared (even 1 MiB per 2^40 would show).
    EXPECT_LT(seconds, 2.0);
    EXPECT_LT(rss_after, rss_before + (32ull << 20)) << rss_before << " -> " << rss_after;
  }
  ExpectUnchangedAndServing();
}

INSTANTIATE_TEST_SUITE_P(Table, BadUploadTest,
                         ::testing::Combine(::testing::Values(Transport::kInProcess,
                                                              Transport::kTcp),
                                            ::testing::ValuesIn(Cases())),
                         [](const ::testing::TestParamInfo<std::tuple<Transport, UploadCase>>& p) {
                           return std::get<1>(p.param).name + "_" +
                                  TransportName(std::get<0>(p.param));
                         });

// A message above the server's max_message_bytes is refused by gRPC itself,
// before the service sees it.
TEST(OversizedMessageTest, ChunkAboveMaxMessageBytesIsResourceExhausted) {
  for (Transport t : {Transport::kInProcess, Transport::kTcp}) {
    SCOPED_TRACE(TransportName(t));
    service::ServerOptions o;
    o.max_message_bytes = 1 << 20;
    ServerFixture fx(t, o);
    client::SceneData big = BoxScene();
    big.vertices.resize(3 * 100'000, 0.5f);  // 1.2 MB in one chunk
    const grpc::Status s = RawUpload(fx.client(), UploadMessages(big, BadInputTest::Options()));
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
    auto list = fx.client().ListScenes();
    ASSERT_TRUE(list.ok());
    EXPECT_TRUE(list->empty());
    EXPECT_TRUE(fx.client().Upload(BoxScene(), BadInputTest::Options()).ok());  // still serving
  }
}

}  // namespace
}  // namespace relight::testing
