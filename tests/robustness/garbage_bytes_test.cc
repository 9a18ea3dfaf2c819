// Bytes that are not the method's message (docs/robustness.md, "Bad input",
// last rows), sent through a generic stub so no client-side serialization
// gets in the way. gRPC's callback API decodes before the service sees a
// message: on a stream an undecodable message reads like the end of the
// stream, on a unary call gRPC itself answers. Either way the server keeps
// serving and nothing stored changes.
#include "tests/robustness/robustness_fixture.h"

namespace relight::testing {
namespace {

// Not protobuf: a tag with the invalid wire type 7, then junk.
const std::string kGarbage("\x0f\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01", 11);
// Field 1 (a message) claiming 16 bytes where there are 2.
const std::string kTruncated("\x0a\x10\x01\x02", 4);

class GarbageBytesTest : public ::testing::TestWithParam<Transport>, public BadInputTest {
 protected:
  GarbageBytesTest() : BadInputTest(GetParam()) {}

  std::string GoodRelight(uint64_t request_id) {
    v1::RelightRequest r;
    r.set_scene_id(ready_id());
    r.set_request_id(request_id);
    for (int k = 0; k < 3 * num_patches(); ++k) r.mutable_dense()->add_rgb(0.25f);
    return r.SerializeAsString();
  }
};

TEST_P(GarbageBytesTest, UploadOfGarbageIsInvalidArgument) {
  for (const std::string& bytes : {kGarbage, kTruncated}) {
    const RawCallResult r = RawCall(Channel(), "/relight.v1.Relight/UploadScene", {bytes});
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << r.status.error_message();
    EXPECT_NE(r.status.error_message().find("upload ended without a SceneHeader"),
              std::string::npos)
        << r.status.error_message();
  }
  ExpectUnchangedAndServing();
}

TEST_P(GarbageBytesTest, UploadWithGarbageAfterTheHeaderIsInvalidArgument) {
  const std::vector<v1::UploadSceneRequest> m = UploadMessages(BoxScene(), Options());
  const RawCallResult r = RawCall(Channel(), "/relight.v1.Relight/UploadScene",
                                  {m[0].SerializeAsString(), kGarbage, m[1].SerializeAsString()});
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << r.status.error_message();
  EXPECT_NE(r.status.error_message().find(
                "upload ended with 0 vertices and 0 faces, header declared 8 and 6"),
            std::string::npos)
      << r.status.error_message();
  ExpectUnchangedAndServing();
}

TEST_P(GarbageBytesTest, UploadOfWrongWireTypesIsInvalidArgument) {
  // Field 1 (header, a message) sent as a varint: protobuf keeps it as an
  // unknown field, so the message parses with neither header nor chunk.
  const RawCallResult r =
      RawCall(Channel(), "/relight.v1.Relight/UploadScene", {std::string("\x08\x01", 2)});
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << r.status.error_message();
  EXPECT_NE(r.status.error_message().find("upload message 0 has neither header nor chunk"),
            std::string::npos)
      << r.status.error_message();
  ExpectUnchangedAndServing();
}

TEST_P(GarbageBytesTest, RelightStreamEndsAtGarbageAfterAnsweringWhatCameBefore) {
  const RawCallResult r =
      RawCall(Channel(), "/relight.v1.Relight/Relight", {GoodRelight(1), kGarbage});
  EXPECT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_EQ(r.responses.size(), 1u);
  v1::RelightResponse first;
  ASSERT_TRUE(first.ParseFromString(r.responses[0]));
  EXPECT_EQ(first.request_id(), 1u);
  EXPECT_EQ(first.error().code(), 0) << first.error().message();
  const RawCallResult only = RawCall(Channel(), "/relight.v1.Relight/Relight", {kTruncated});
  EXPECT_TRUE(only.status.ok()) << only.status.error_message();
  EXPECT_TRUE(only.responses.empty());
  ExpectUnchangedAndServing();
}

TEST_P(GarbageBytesTest, SolveOfGarbageIsRefusedByGrpc) {
  for (const std::string& bytes : {kGarbage, kTruncated}) {
    const RawCallResult r = RawCall(Channel(), "/relight.v1.Relight/Solve", {bytes});
    // gRPC 1.51's callback server answers a request it cannot decode with
    // UNIMPLEMENTED before any handler runs.
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::UNIMPLEMENTED) << r.status.error_message();
    EXPECT_TRUE(r.responses.empty());
  }
  ExpectUnchangedAndServing();
}

TEST_P(GarbageBytesTest, UnknownMethodIsUnimplemented) {
  const RawCallResult r = RawCall(Channel(), "/relight.v1.Relight/NoSuchMethod", {kGarbage});
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::UNIMPLEMENTED) << r.status.error_message();
  ExpectUnchangedAndServing();
}

INSTANTIATE_TEST_SUITE_P(Transports, GarbageBytesTest,
                         ::testing::Values(Transport::kInProcess, Transport::kTcp),
                         [](const ::testing::TestParamInfo<Transport>& p) {
                           return TransportName(p.param);
                         });

}  // namespace
}  // namespace relight::testing
