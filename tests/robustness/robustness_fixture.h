// Shared pieces of the bad-input tests (docs/robustness.md, "Bad input"): a
// running server with one READY scene, a snapshot of everything a bad input
// must leave alone (ListScenes, the SQLite store, a reference relight), and
// raw ways of talking to the server that the client library never uses
// (hand-built upload streams, undecodable bytes through a generic stub).
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "tests/service/service_fixture.h"

namespace relight::testing {

std::string TransportName(Transport t);

// The messages client::Client::Upload would send for `scene`, in one chunk.
std::vector<v1::UploadSceneRequest> UploadMessages(const client::SceneData& scene,
                                                   const client::UploadOptions& options);

// Sends `messages` as one UploadScene stream (stops writing at the first
// failed write) and returns the final status.
grpc::Status RawUpload(client::Client& client, const std::vector<v1::UploadSceneRequest>& messages,
                       v1::UploadSceneResponse* response = nullptr);

// What a generic-stub call saw: the final status and every response message
// (raw bytes).
struct RawCallResult {
  grpc::Status status;
  std::vector<std::string> responses;
};

// Calls `method` ("/relight.v1.Relight/Solve") on `channel` as a stream of
// raw messages: writes each of `messages` unparsed, half-closes, reads until
// the server ends the call.
RawCallResult RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                      const std::vector<std::string>& messages);

// Every bad-input test runs against this: a server (in-process or TCP) with
// the box scene READY at a coarse mesh. SetUp records the baseline;
// ExpectUnchangedAndServing() checks it after the bad input.
class BadInputTest {
 public:
  explicit BadInputTest(Transport transport);

  ServerFixture& fx() { return fx_; }
  const std::string& ready_id() const { return ready_id_; }
  int num_patches() const { return num_patches_; }
  std::shared_ptr<grpc::Channel> Channel();

  // The stored and listed state equals the baseline, a good relight of the
  // READY scene is bit-identical to the baseline's, and a good upload of the
  // same scene is still a cache hit.
  void ExpectUnchangedAndServing();

  // ListScenes, one ShortDebugString per scene, sorted.
  std::vector<std::string> ListedScenes();
  // The store's scenes, streams and chunk checksums (not the LRU columns,
  // which a read may touch), as text.
  std::string StoreDigest();

  static client::UploadOptions Options() { return BoxUploadOptions(0.5); }

 private:
  v1::RelightRequest ReferenceRequest() const;

  ServerFixture fx_;
  Transport transport_;
  std::string ready_id_;
  int num_patches_ = 0;
  std::vector<std::string> listed_;
  std::string store_digest_;
  std::vector<float> reference_radiosity_;
};

}  // namespace relight::testing
