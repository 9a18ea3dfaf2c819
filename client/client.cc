#include "client/client.h"

#include <cstring>

#include "server/grpc_status/grpc_status.h"

namespace relight::client {

grpc::ChannelArguments ChannelArguments() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  return args;
}

std::unique_ptr<Client> Client::Connect(const ConnectOptions& o) {
  std::shared_ptr<grpc::ChannelCredentials> creds;
  grpc::ChannelArguments args = ChannelArguments();
  if (o.tls) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = o.root_cert_pem;
    creds = grpc::SslCredentials(ssl);
    if (!o.tls_server_name.empty()) args.SetSslTargetNameOverride(o.tls_server_name);
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  return std::make_unique<Client>(grpc::CreateCustomChannel(o.address, creds, args), o.token);
}

Client::Client(std::shared_ptr<grpc::Channel> channel, std::string token)
    : channel_(std::move(channel)),
      stub_(v1::Relight::NewStub(channel_)),
      token_(std::move(token)) {}

void Client::Prepare(grpc::ClientContext* ctx) const {
  if (!token_.empty()) ctx->AddMetadata("authorization", "Bearer " + token_);
}

template <typename Request, typename Response>
StatusOr<Response> Client::Call(grpc::Status (v1::Relight::Stub::*method)(grpc::ClientContext*,
                                                                          const Request&,
                                                                          Response*),
                                const Request& request, std::chrono::milliseconds timeout) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  if (timeout.count() > 0) ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  Response out;
  const grpc::Status s = (stub_.get()->*method)(&ctx, request, &out);
  if (!s.ok()) return FromGrpcStatus(s);
  return out;
}

StatusOr<v1::UploadSceneResponse> Client::Upload(const SceneData& scene, const UploadOptions& o) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::UploadSceneResponse response;
  auto writer = stub_->UploadScene(&ctx, &response);
  v1::UploadSceneRequest msg;
  v1::SceneHeader* h = msg.mutable_header();
  h->set_name(o.name);
  *h->mutable_meshing() = o.meshing;
  *h->mutable_quality() = o.quality;
  for (const v1::Surface& s : scene.surfaces) *h->add_surfaces() = s;
  h->set_num_vertices(scene.vertices.size() / 3);
  h->set_num_faces(scene.faces.size() / 5);
  h->set_total_bytes(4 * (scene.vertices.size() + scene.faces.size()));
  bool ok = writer->Write(msg);
  // Whole vertices and faces per chunk, about chunk_bytes each.
  const std::size_t vertex_floats = std::max<std::size_t>(3, o.chunk_bytes / 12 * 3);
  const std::size_t face_values = std::max<std::size_t>(5, o.chunk_bytes / 20 * 5);
  uint64_t seq = 0;
  for (std::size_t v = 0; ok && v < scene.vertices.size(); v += vertex_floats) {
    msg.Clear();
    v1::SceneChunk* c = msg.mutable_chunk();
    c->set_sequence(seq++);
    const std::size_t end = std::min(scene.vertices.size(), v + vertex_floats);
    c->mutable_vertices()->Add(scene.vertices.begin() + static_cast<std::ptrdiff_t>(v),
                               scene.vertices.begin() + static_cast<std::ptrdiff_t>(end));
    ok = writer->Write(msg);
  }
  for (std::size_t f = 0; ok && f < scene.faces.size(); f += face_values) {
    msg.Clear();
    v1::SceneChunk* c = msg.mutable_chunk();
    c->set_sequence(seq++);
    const std::size_t end = std::min(scene.faces.size(), f + face_values);
    c->mutable_faces()->Add(scene.faces.begin() + static_cast<std::ptrdiff_t>(f),
                            scene.faces.begin() + static_cast<std::ptrdiff_t>(end));
    ok = writer->Write(msg);
  }
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  if (!s.ok()) return FromGrpcStatus(s);
  return response;
}

StatusOr<v1::SceneStatus> Client::WaitReady(
    const std::string& id, const std::function<void(const v1::SceneStatus&)>& progress,
    std::chrono::seconds timeout) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  v1::WatchSceneRequest req;
  req.set_scene_id(id);
  auto reader = stub_->WatchScene(&ctx, req);
  v1::SceneStatus st, last;
  bool seen = false;
  while (reader->Read(&st)) {
    if (progress) progress(st);
    last = st;
    seen = true;
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return FromGrpcStatus(s);
  if (!seen) return InternalError("WatchScene ended without a status");
  if (last.state() == v1::FAILED)
    return FailedPreconditionError("scene " + id + " FAILED: " + last.failure());
  return last;
}

StatusOr<v1::SceneStatus> Client::GetScene(const std::string& id) {
  v1::GetSceneRequest req;
  req.set_scene_id(id);
  return Call(&v1::Relight::Stub::GetScene, req);
}

StatusOr<std::vector<v1::SceneStatus>> Client::ListScenes() {
  RELIGHT_ASSIGN_OR_RETURN(v1::ListScenesResponse out,
                           Call(&v1::Relight::Stub::ListScenes, v1::ListScenesRequest()));
  return std::vector<v1::SceneStatus>(out.scenes().begin(), out.scenes().end());
}

StatusOr<bool> Client::DeleteScene(const std::string& id) {
  v1::DeleteSceneRequest req;
  req.set_scene_id(id);
  RELIGHT_ASSIGN_OR_RETURN(v1::DeleteSceneResponse out, Call(&v1::Relight::Stub::DeleteScene, req));
  return out.existed();
}

StatusOr<std::vector<v1::PatchChunk>> Client::GetPatches(const std::string& id) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::GetPatchesRequest req;
  req.set_scene_id(id);
  auto reader = stub_->GetPatches(&ctx, req);
  std::vector<v1::PatchChunk> chunks;
  v1::PatchChunk c;
  while (reader->Read(&c)) chunks.push_back(c);
  grpc::Status s = reader->Finish();
  if (!s.ok()) return FromGrpcStatus(s);
  return chunks;
}

StatusOr<Patches> Client::FetchPatches(const std::string& id) {
  RELIGHT_ASSIGN_OR_RETURN(std::vector<v1::PatchChunk> chunks, GetPatches(id));
  return AssemblePatches(chunks);
}

StatusOr<Patches> AssemblePatches(const std::vector<v1::PatchChunk>& chunks) {
  Patches p;
  if (chunks.empty()) return DataLossError("GetPatches sent no chunk");
  const uint32_t total = chunks[0].total_patches();
  p.num_patches = static_cast<int>(total);
  const v1::PatchChunk& first = chunks[0];
  p.vertex_positions.assign(first.vertex_positions().begin(), first.vertex_positions().end());
  p.patch_vertices.assign(first.patch_vertices().begin(), first.patch_vertices().end());
  p.surface_names.assign(first.surface_names().begin(), first.surface_names().end());
  uint32_t next = 0;
  for (std::size_t k = 0; k < chunks.size(); ++k) {
    const v1::PatchChunk& c = chunks[k];
    const std::string where = "patch chunk " + std::to_string(k) + ": ";
    if (c.first_patch() != next || c.total_patches() != total) {
      return DataLossError(where + "first_patch " + std::to_string(c.first_patch()) +
                           ", expected " + std::to_string(next));
    }
    const int count = static_cast<int>(c.count());
    if (c.corners_size() != 12 * count || c.normals_size() != 3 * count ||
        c.centroids_size() != 3 * count || c.areas_m2_size() != count ||
        c.surface_ids_size() != count) {
      return DataLossError(where + "arrays do not match its count " + std::to_string(count));
    }
    p.corners.insert(p.corners.end(), c.corners().begin(), c.corners().end());
    p.normals.insert(p.normals.end(), c.normals().begin(), c.normals().end());
    p.centroids.insert(p.centroids.end(), c.centroids().begin(), c.centroids().end());
    p.areas_m2.insert(p.areas_m2.end(), c.areas_m2().begin(), c.areas_m2().end());
    p.surface_ids.insert(p.surface_ids.end(), c.surface_ids().begin(), c.surface_ids().end());
    next += c.count();
  }
  if (next != total) {
    return DataLossError("patch chunks carry " + std::to_string(next) + " of " +
                         std::to_string(total) + " patches");
  }
  if (p.patch_vertices.size() != 4 * static_cast<std::size_t>(total) ||
      p.vertex_positions.size() % 3 != 0) {
    return DataLossError("vertex map has " + std::to_string(p.patch_vertices.size()) +
                         " patch corners for " + std::to_string(total) + " patches");
  }
  const auto nv = static_cast<uint32_t>(p.num_vertices());
  for (std::size_t i = 0; i < p.patch_vertices.size(); ++i) {
    if (p.patch_vertices[i] >= nv) {
      return DataLossError("patch " + std::to_string(i / 4) + " corner " + std::to_string(i % 4) +
                           " is vertex " + std::to_string(p.patch_vertices[i]) + " of " +
                           std::to_string(nv));
    }
  }
  for (std::size_t i = 0; i < p.surface_ids.size(); ++i) {
    if (p.surface_ids[i] >= p.surface_names.size()) {
      return DataLossError("patch " + std::to_string(i) + " has surface id " +
                           std::to_string(p.surface_ids[i]) + " of " +
                           std::to_string(p.surface_names.size()));
    }
  }
  return p;
}

StatusOr<v1::RelightResponse> Client::Solve(const v1::RelightRequest& request,
                                            std::chrono::milliseconds timeout) {
  return Call(&v1::Relight::Stub::Solve, request, timeout);
}

StatusOr<v1::ServerStats> Client::GetServerStats() {
  return Call(&v1::Relight::Stub::GetServerStats, v1::GetServerStatsRequest());
}

StatusOr<v1::LayoutStatus> Client::UpdateLayout(const v1::UpdateLayoutRequest& request) {
  return Call(&v1::Relight::Stub::UpdateLayout, request);
}

StatusOr<v1::LayoutStatus> Client::GetLayout(const std::string& id, bool include_photometry) {
  v1::GetLayoutRequest req;
  req.set_scene_id(id);
  req.set_include_photometry(include_photometry);
  return Call(&v1::Relight::Stub::GetLayout, req);
}

StatusOr<v1::CalculationsStatus> Client::UpdateCalculations(
    const v1::UpdateCalculationsRequest& request) {
  return Call(&v1::Relight::Stub::UpdateCalculations, request);
}

StatusOr<v1::CalculationsStatus> Client::GetCalculations(const std::string& id,
                                                         bool include_points) {
  v1::GetCalculationsRequest req;
  req.set_scene_id(id);
  req.set_include_points(include_points);
  return Call(&v1::Relight::Stub::GetCalculations, req);
}

std::unique_ptr<RelightStream> Client::OpenRelightStream() {
  auto stream = std::unique_ptr<RelightStream>(new RelightStream());
  stream->ctx_ = std::make_unique<grpc::ClientContext>();
  Prepare(stream->ctx_.get());
  stream->stream_ = stub_->Relight(stream->ctx_.get());
  return stream;
}

bool RelightStream::Write(const v1::RelightRequest& request) { return stream_->Write(request); }
bool RelightStream::Read(v1::RelightResponse* response) { return stream_->Read(response); }
Status RelightStream::Close() {
  if (!writes_done_) {
    stream_->WritesDone();
    writes_done_ = true;
  }
  v1::RelightResponse drain;
  while (stream_->Read(&drain)) {
  }
  return FromGrpcStatus(stream_->Finish());
}

std::vector<float> Radiosity(const v1::RelightResponse& r) {
  if (!r.radiosity_le().empty()) {
    std::vector<float> out(r.radiosity_le().size() / sizeof(float));
    std::memcpy(out.data(), r.radiosity_le().data(), out.size() * sizeof(float));
    return out;
  }
  return std::vector<float>(r.radiosity().begin(), r.radiosity().end());
}

}  // namespace relight::client
