// Bad relight requests and lookups (docs/robustness.md, "Bad input"): each
// case is sent as a unary Solve (the error is the RPC status) and on a
// Relight stream between two good requests (the error is in its own
// response, the stream stays open and the good ones are answered). Nothing
// stored or listed changes.
#include <functional>
#include <limits>

#include "tests/robustness/robustness_fixture.h"

namespace relight::testing {
namespace {

struct RequestCase {
  std::string name;
  // From the READY scene's id and patch count.
  std::function<v1::RelightRequest(const std::string& id, int n)> request;
  grpc::StatusCode code;
  std::vector<std::string> message_contains;  // "$n": the patch count
  // gtest prints parameters on failure: the name, not the bytes.
  friend void PrintTo(const RequestCase& c, std::ostream* os) { *os << c.name; }
};

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

v1::RelightRequest Dense(const std::string& id, int values, float value = 0.5f) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(7);
  r.mutable_dense();  // set even when empty
  for (int k = 0; k < values; ++k) r.mutable_dense()->add_rgb(value);
  return r;
}

v1::RelightRequest Sparse(const std::string& id, std::vector<uint32_t> patches,
                          std::vector<float> rgb) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(7);
  r.mutable_sparse()->mutable_patches()->Add(patches.begin(), patches.end());
  r.mutable_sparse()->mutable_rgb()->Add(rgb.begin(), rgb.end());
  return r;
}

v1::RelightRequest Groups(const std::string& id, const std::string& group, float scale,
                          const std::string& override_surface = "", float override_value = 0) {
  v1::RelightRequest r;
  r.set_scene_id(id);
  r.set_request_id(7);
  v1::Rgb s;
  s.set_r(scale);
  s.set_g(1);
  s.set_b(1);
  (*r.mutable_groups()->mutable_scales())[group] = s;
  if (!override_surface.empty()) {
    v1::Rgb o;
    o.set_r(1);
    o.set_g(override_value);
    o.set_b(1);
    (*r.mutable_groups()->mutable_surface_overrides())[override_surface] = o;
  }
  return r;
}

const auto kInvalid = grpc::StatusCode::INVALID_ARGUMENT;
const auto kNotFound = grpc::StatusCode::NOT_FOUND;

std::vector<RequestCase> Cases() {
  return {
      {"DenseTooShort",
       [](auto& id, int n) { return Dense(id, 3 * n - 1); },
       kInvalid,
       {"dense emission has $3n-1 values, expected $3n (3 per patch, $n patches)"}},
      {"DenseTooLong",
       [](auto& id, int n) { return Dense(id, 3 * n + 3); },
       kInvalid,
       {"dense emission has $3n+3 values, expected $3n"}},
      {"DenseEmpty",
       [](auto& id, int) { return Dense(id, 0); },
       kInvalid,
       {"dense emission has 0 values, expected $3n"}},
      {"DenseNaN",
       [](auto& id, int n) {
         v1::RelightRequest r = Dense(id, 3 * n);
         r.mutable_dense()->set_rgb(4, kNaN);
         return r;
       },
       kInvalid,
       {"dense emission of patch 1.g = nan must be non-negative and finite"}},
      {"DenseNegative",
       [](auto& id, int n) {
         v1::RelightRequest r = Dense(id, 3 * n);
         r.mutable_dense()->set_rgb(8, -2.0f);
         return r;
       },
       kInvalid,
       {"dense emission of patch 2.b = -2"}},
      {"DenseInfinite",
       [](auto& id, int n) { return Dense(id, 3 * n, kInf); },
       kInvalid,
       {"dense emission of patch 0.r = inf"}},
      {"SparseIndexOutOfRange",
       [](auto& id, int n) {
         return Sparse(id, {0, static_cast<uint32_t>(n)}, {1, 1, 1, 1, 1, 1});
       },
       kInvalid,
       {"sparse emission entry 1: patch $n out of range ($n patches)"}},
      {"SparseIndexMaxUint32",
       [](auto& id, int) {
         return Sparse(id, {0xFFFFFFFFu}, {1, 1, 1});
       },
       kInvalid,
       {"sparse emission entry 0: patch 4294967295 out of range"}},
      {"SparseRgbTooShort",
       [](auto& id, int) {
         return Sparse(id, {0, 1}, {1, 1, 1, 1, 1});
       },
       kInvalid,
       {"sparse emission has 2 patches but 5 values (expected 3 per patch)"}},
      {"SparseRgbTooLong",
       [](auto& id, int) {
         return Sparse(id, {0}, {1, 1, 1, 1});
       },
       kInvalid,
       {"sparse emission has 1 patches but 4 values"}},
      {"SparseNaN",
       [](auto& id, int) {
         return Sparse(id, {3}, {1, kNaN, 1});
       },
       kInvalid,
       {"sparse emission entry 0 (patch 3).g = nan"}},
      {"NoEmission",
       [](auto& id, int) {
         v1::RelightRequest r;
         r.set_scene_id(id);
         r.set_request_id(9);
         return r;
       },
       kInvalid,
       {"request 9 has no emission"}},
      {"PatchSubsetOutOfRange",
       [](auto& id, int n) {
         v1::RelightRequest r = Dense(id, 3 * n);
         r.add_patch_subset(0);
         r.add_patch_subset(static_cast<uint32_t>(n));
         return r;
       },
       kInvalid,
       {"patch_subset entry 1: patch $n out of range ($n patches)"}},
      {"UnknownScene",
       [](auto&, int n) { return Dense("no-such-scene", 3 * n); },
       kNotFound,
       {"unknown scene no-such-scene"}},
      {"EmptySceneId", [](auto&, int n) { return Dense("", 3 * n); }, kNotFound, {"unknown scene"}},
      // The status message echoes the id; gRPC metadata cannot carry 100 KB,
      // so the server cuts it (the stream's in-body message is whole).
      {"LongUnknownSceneId",
       [](auto&, int n) { return Dense(std::string(100'000, 'x'), 3 * n); },
       kNotFound,
       {"unknown scene xxxx"}},
      {"LongNonAsciiSceneId",
       [](auto&, int n) {
         std::string id;
         for (int k = 0; k < 20'000; ++k) id += "\xc3\xa9";  // U+00E9, 3 bytes each on the wire
         return Dense(id, 3 * n);
       },
       kNotFound,
       {"unknown scene \xc3\xa9"}},
      {"UnknownGroup",
       [](auto& id, int) { return Groups(id, "nope", 1); },
       kNotFound,
       {"emitter group \"nope\" is not in scene"}},
      {"NegativeGroupScale",
       [](auto& id, int) { return Groups(id, "ceiling", -1); },
       kInvalid,
       {"scale of group \"ceiling\".r = -1"}},
      {"NaNGroupScale",
       [](auto& id, int) { return Groups(id, "front", kNaN); },
       kInvalid,
       {"scale of group \"front\".r = nan"}},
      {"UnknownOverrideSurface",
       [](auto& id, int) { return Groups(id, "ceiling", 1, "nope", 1); },
       kNotFound,
       {"surface \"nope\" is not in scene"}},
      {"NegativeOverride",
       [](auto& id, int) { return Groups(id, "ceiling", 1, "floor", -3); },
       kInvalid,
       {"override of surface \"floor\".g = -3"}},
  };
}

std::string Expand(std::string text, int n) {
  const std::pair<std::string, int> keys[] = {
      {"$3n-1", 3 * n - 1}, {"$3n+3", 3 * n + 3}, {"$3n", 3 * n}, {"$n", n}};
  for (const auto& [key, value] : keys) {
    for (std::size_t at = text.find(key); at != std::string::npos; at = text.find(key)) {
      text.replace(at, key.size(), std::to_string(value));
    }
  }
  return text;
}

class BadRequestTest : public ::testing::TestWithParam<std::tuple<Transport, RequestCase>>,
                       public BadInputTest {
 protected:
  BadRequestTest() : BadInputTest(std::get<0>(GetParam())) {}

  void ExpectError(int code, const std::string& message, const RequestCase& c) {
    EXPECT_EQ(code, static_cast<int>(c.code)) << message;
    for (const std::string& part : c.message_contains) {
      const std::string want = Expand(part, num_patches());
      EXPECT_NE(message.find(want), std::string::npos)
          << "message \"" << message.substr(0, 300) << "\" does not contain \"" << want << "\"";
    }
  }
};

TEST_P(BadRequestTest, GetsItsStatusOnSolveAndOnTheStream) {
  const RequestCase& c = std::get<1>(GetParam());
  ASSERT_FALSE(ready_id().empty());
  const v1::RelightRequest bad = c.request(ready_id(), num_patches());

  auto unary = fx().client().Solve(bad);
  ASSERT_FALSE(unary.ok());
  ExpectError(static_cast<int>(unary.status().code()), std::string(unary.status().message()), c);

  v1::RelightRequest good = Dense(ready_id(), 3 * num_patches());
  auto stream = fx().client().OpenRelightStream();
  good.set_request_id(1);
  ASSERT_TRUE(stream->Write(good));
  v1::RelightRequest bad_on_stream = bad;
  bad_on_stream.set_request_id(2);
  ASSERT_TRUE(stream->Write(bad_on_stream));
  good.set_request_id(3);
  ASSERT_TRUE(stream->Write(good));
  for (uint64_t id : {1, 2, 3}) {
    v1::RelightResponse r;
    ASSERT_TRUE(stream->Read(&r)) << "response " << id;
    EXPECT_EQ(r.request_id(), id);
    if (id == 2) {
      // The stream's copy of "request 9 has no emission" names request 2.
      RequestCase renamed = c;
      for (std::string& part : renamed.message_contains) {
        if (part.rfind("request ", 0) == 0) part = "request 2 has no emission";
      }
      ExpectError(r.error().code(), r.error().message(), renamed);
    } else {
      EXPECT_EQ(r.error().code(), 0) << r.error().message();
      EXPECT_EQ(r.num_patches(), static_cast<uint32_t>(num_patches()));
    }
  }
  EXPECT_TRUE(stream->Close().ok());
  ExpectUnchangedAndServing();
}

INSTANTIATE_TEST_SUITE_P(Table, BadRequestTest,
                         ::testing::Combine(::testing::Values(Transport::kInProcess,
                                                              Transport::kTcp),
                                            ::testing::ValuesIn(Cases())),
                         [](const ::testing::TestParamInfo<std::tuple<Transport, RequestCase>>& p) {
                           return std::get<1>(p.param).name + "_" +
                                  TransportName(std::get<0>(p.param));
                         });

// Lookups of a scene that does not exist, on every RPC that takes an id.
class UnknownSceneTest : public ::testing::TestWithParam<Transport>, public BadInputTest {
 protected:
  UnknownSceneTest() : BadInputTest(GetParam()) {}
};

TEST_P(UnknownSceneTest, EveryRpcSaysNotFoundAndNothingChanges) {
  client::Client& c = fx().client();
  auto get = c.GetScene("no-such-scene");
  EXPECT_EQ(get.status().code(), StatusCode::kNotFound);
  EXPECT_NE(get.status().message().find("unknown scene no-such-scene"), std::string::npos);
  auto patches = c.GetPatches("no-such-scene");
  EXPECT_EQ(patches.status().code(), StatusCode::kNotFound);
  EXPECT_NE(patches.status().message().find("no-such-scene"), std::string::npos);
  auto watch = c.WaitReady("no-such-scene");
  EXPECT_EQ(watch.status().code(), StatusCode::kNotFound);
  EXPECT_NE(watch.status().message().find("no-such-scene"), std::string::npos);
  auto deleted = c.DeleteScene("no-such-scene");
  ASSERT_TRUE(deleted.ok()) << deleted.status().ToString();
  EXPECT_FALSE(*deleted);  // DeleteScene of an unknown id is OK, existed = false
  ExpectUnchangedAndServing();
}

INSTANTIATE_TEST_SUITE_P(Transports, UnknownSceneTest,
                         ::testing::Values(Transport::kInProcess, Transport::kTcp),
                         [](const ::testing::TestParamInfo<Transport>& p) {
                           return TransportName(p.param);
                         });

}  // namespace
}  // namespace relight::testing
