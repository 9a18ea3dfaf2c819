#include "tests/faults/fault_test_util.h"

#include <random>

#include "tests/service/service_fixture.h"

namespace relight::faults {

client::SceneData Box() { return testing::BoxScene(); }

client::UploadOptions BoxOptions(double max_edge_m, const std::string& name) {
  client::UploadOptions o = testing::BoxUploadOptions(max_edge_m);
  o.name = name;
  return o;
}

std::vector<v1::RelightRequest> ProbeRequests(const std::string& scene_id, int num_patches) {
  std::vector<v1::RelightRequest> out;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  v1::RelightRequest dense;
  dense.set_scene_id(scene_id);
  dense.set_request_id(1);
  for (int i = 0; i < 3 * num_patches; ++i)
    dense.mutable_dense()->add_rgb(u(rng) < 0.2f ? 4 * u(rng) : 0.0f);
  out.push_back(dense);
  v1::RelightRequest sparse;
  sparse.set_scene_id(scene_id);
  sparse.set_request_id(2);
  for (int k = 0; k < 4; ++k) {
    sparse.mutable_sparse()->add_patches(
        static_cast<uint32_t>(rng() % static_cast<uint32_t>(num_patches)));
    for (int c = 0; c < 3; ++c) sparse.mutable_sparse()->add_rgb(1.0f + float(k + c));
  }
  out.push_back(sparse);
  v1::RelightRequest groups;
  groups.set_scene_id(scene_id);
  groups.set_request_id(3);
  groups.set_encoding(v1::FLOAT_LE_BYTES);
  v1::Rgb c;
  c.set_r(0.8f);
  c.set_g(0.4f);
  c.set_b(0.2f);
  (*groups.mutable_groups()->mutable_scales())["ceiling"] = c;
  c.set_r(1.5f);
  (*groups.mutable_groups()->mutable_scales())["front"] = c;
  out.push_back(groups);
  return out;
}

StatusOr<std::vector<std::vector<float>>> Answers(client::Client& client,
                                                  const std::vector<v1::RelightRequest>& requests) {
  std::vector<std::vector<float>> out;
  for (const v1::RelightRequest& r : requests) {
    StatusOr<v1::RelightResponse> resp = client.Solve(r, std::chrono::milliseconds(60000));
    if (!resp.ok()) return resp.status();
    out.push_back(client::Radiosity(*resp));
  }
  return out;
}

StatusOr<std::string> UploadReady(client::Client& client, const client::SceneData& scene,
                                  const client::UploadOptions& options) {
  StatusOr<v1::UploadSceneResponse> up = client.Upload(scene, options);
  if (!up.ok()) return up.status();
  StatusOr<v1::SceneStatus> ready = client.WaitReady(up->scene_id(), {}, std::chrono::seconds(300));
  if (!ready.ok()) return ready.status();
  return up->scene_id();
}

}  // namespace relight::faults
