#include "tests/robustness/robustness_fixture.h"

#include <grpcpp/generic/generic_stub.h>
#include <sqlite3.h>

#include <algorithm>

namespace relight::testing {

std::string TransportName(Transport t) { return t == Transport::kInProcess ? "InProcess" : "Tcp"; }

std::vector<v1::UploadSceneRequest> UploadMessages(const client::SceneData& scene,
                                                   const client::UploadOptions& options) {
  std::vector<v1::UploadSceneRequest> out(2);
  v1::SceneHeader* h = out[0].mutable_header();
  h->set_name(options.name);
  *h->mutable_meshing() = options.meshing;
  *h->mutable_quality() = options.quality;
  for (const v1::Surface& s : scene.surfaces) *h->add_surfaces() = s;
  h->set_num_vertices(scene.vertices.size() / 3);
  h->set_num_faces(scene.faces.size() / 5);
  h->set_total_bytes(4 * (scene.vertices.size() + scene.faces.size()));
  v1::SceneChunk* c = out[1].mutable_chunk();
  c->set_sequence(0);
  c->mutable_vertices()->Add(scene.vertices.begin(), scene.vertices.end());
  c->mutable_faces()->Add(scene.faces.begin(), scene.faces.end());
  return out;
}

grpc::Status RawUpload(client::Client& client, const std::vector<v1::UploadSceneRequest>& messages,
                       v1::UploadSceneResponse* response) {
  grpc::ClientContext ctx;
  client.Prepare(&ctx);
  v1::UploadSceneResponse ignored;
  auto writer = client.stub()->UploadScene(&ctx, response != nullptr ? response : &ignored);
  for (const v1::UploadSceneRequest& m : messages) {
    if (!writer->Write(m)) break;  // the server already answered
  }
  writer->WritesDone();
  return writer->Finish();
}

RawCallResult RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                      const std::vector<std::string>& messages) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call = stub.PrepareCall(&ctx, method, &cq);
  intptr_t next_tag = 1;
  // One operation at a time: start it, wait for its tag.
  auto await = [&](intptr_t tag) {
    void* got = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&got, &ok));
    EXPECT_EQ(got, reinterpret_cast<void*>(tag));
    return ok;
  };
  RawCallResult result;
  call->StartCall(reinterpret_cast<void*>(next_tag));
  bool open = await(next_tag++);
  for (const std::string& m : messages) {
    if (!open) break;
    grpc::Slice slice(m.data(), m.size());
    grpc::ByteBuffer buffer(&slice, 1);
    call->Write(buffer, reinterpret_cast<void*>(next_tag));
    open = await(next_tag++);
  }
  if (open) {
    call->WritesDone(reinterpret_cast<void*>(next_tag));
    await(next_tag++);
  }
  for (;;) {
    grpc::ByteBuffer buffer;
    call->Read(&buffer, reinterpret_cast<void*>(next_tag));
    if (!await(next_tag++)) break;
    std::vector<grpc::Slice> slices;
    EXPECT_TRUE(buffer.Dump(&slices).ok());
    std::string bytes;
    for (const grpc::Slice& s : slices)
      bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
    result.responses.push_back(std::move(bytes));
  }
  call->Finish(&result.status, reinterpret_cast<void*>(next_tag));
  await(next_tag++);
  cq.Shutdown();
  void* tag = nullptr;
  bool ok = false;
  while (cq.Next(&tag, &ok)) {
  }
  return result;
}

BadInputTest::BadInputTest(Transport transport) : fx_(transport), transport_(transport) {
  auto up = fx_.client().Upload(BoxScene(), Options());
  EXPECT_TRUE(up.ok()) << up.status().ToString();
  if (!up.ok()) return;
  ready_id_ = up->scene_id();
  auto ready = fx_.client().WaitReady(ready_id_);
  EXPECT_TRUE(ready.ok()) << ready.status().ToString();
  num_patches_ = static_cast<int>(up->num_patches());
  auto first = fx_.client().Solve(ReferenceRequest());
  EXPECT_TRUE(first.ok()) << first.status().ToString();
  if (first.ok()) reference_radiosity_ = client::Radiosity(*first);
  listed_ = ListedScenes();
  store_digest_ = StoreDigest();
}

std::shared_ptr<grpc::Channel> BadInputTest::Channel() {
  if (transport_ == Transport::kInProcess) return fx_.server().InProcessChannel();
  return grpc::CreateChannel("127.0.0.1:" + std::to_string(fx_.server().port()),
                             grpc::InsecureChannelCredentials());
}

v1::RelightRequest BadInputTest::ReferenceRequest() const {
  v1::RelightRequest r;
  r.set_scene_id(ready_id_);
  r.set_request_id(424242);
  for (int p = 0; p < num_patches_; ++p) {
    for (int c = 0; c < 3; ++c) r.mutable_dense()->add_rgb(p % 5 == 0 ? 1.0f + float(c) : 0.0f);
  }
  return r;
}

void BadInputTest::ExpectUnchangedAndServing() {
  auto again = fx_.client().Solve(ReferenceRequest());
  ASSERT_TRUE(again.ok()) << "a good request after the bad input: " << again.status().ToString();
  EXPECT_EQ(client::Radiosity(*again), reference_radiosity_);  // bit-identical
  auto reupload = fx_.client().Upload(BoxScene(), Options());
  ASSERT_TRUE(reupload.ok()) << "a good upload after the bad input: "
                             << reupload.status().ToString();
  EXPECT_EQ(reupload->scene_id(), ready_id_);
  EXPECT_TRUE(reupload->cache_hit());
  EXPECT_EQ(ListedScenes(), listed_);
  EXPECT_EQ(StoreDigest(), store_digest_);
}

std::vector<std::string> BadInputTest::ListedScenes() {
  std::vector<std::string> out;
  auto list = fx_.client().ListScenes();
  EXPECT_TRUE(list.ok()) << list.status().ToString();
  if (!list.ok()) return out;
  for (const v1::SceneStatus& s : *list) out.push_back(s.ShortDebugString());
  std::sort(out.begin(), out.end());
  return out;
}

std::string BadInputTest::StoreDigest() {
  sqlite3* db = nullptr;
  std::string out;
  if (sqlite3_open_v2(fx_.options().db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) !=
      SQLITE_OK) {
    ADD_FAILURE() << "cannot open the store: " << sqlite3_errmsg(db);
    sqlite3_close(db);
    return out;
  }
  // The first query spans two literals on purpose; the parentheses tell clang
  // (-Wstring-concatenation) that no comma is missing.
  const char* queries[] = {
      ("SELECT key, name, created_unix_ms, scene_bytes, patch_bytes, factor_bytes, response_bytes,"
       " has_factor, num_patches, factor_kind, factor_format FROM scenes ORDER BY key"),
      "SELECT scene_key, role, size_bytes, num_chunks, xxh3 FROM streams ORDER BY scene_key, role",
      "SELECT count(*), total(xxh3) FROM chunks",
      "SELECT count(*) FROM quarantine",
  };
  for (const char* q : queries) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, q, -1, &st, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << q << ": " << sqlite3_errmsg(db);
      continue;
    }
    while (sqlite3_step(st) == SQLITE_ROW) {
      for (int c = 0; c < sqlite3_column_count(st); ++c) {
        const unsigned char* text = sqlite3_column_text(st, c);
        out += text != nullptr ? reinterpret_cast<const char*>(text) : "NULL";
        out += '|';
      }
      out += '\n';
    }
    sqlite3_finalize(st);
    out += "--\n";
  }
  sqlite3_close(db);
  return out;
}

}  // namespace relight::testing
