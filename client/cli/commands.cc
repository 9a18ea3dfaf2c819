#include "client/cli/commands.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>

#include "client/cli/args.h"
#include "client/cli/calculations.h"
#include "client/cli/emission.h"
#include "client/cli/luminaires.h"
#include "client/cli/progress.h"
#include "client/cli/results.h"
#include "client/cli/scene_source.h"
#include "client/client.h"
#include "client/illuminance_plot.h"
#include "client/layout_file.h"
#include "client/points_file.h"
#include "client/render.h"
#include "server/common/vec3.h"

namespace relight::cli {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// ------------------------------------------------------------ options --

const std::vector<FlagSpec>& GlobalFlags() {
  static const std::vector<FlagSpec> kFlags = {
      {"server", "ADDR", "relightd address (default 127.0.0.1:50051; env RELIGHT_SERVER)"},
      {"token-file", "FILE", "file holding the bearer token (env RELIGHT_TOKEN_FILE)"},
      {"tls", "", "connect with TLS (env RELIGHT_TLS=1)"},
      {"tls-ca", "FILE", "PEM roots to trust for TLS, implies --tls (env RELIGHT_TLS_CA)"},
      {"tls-server-name", "NAME", "expected TLS server name (env RELIGHT_TLS_SERVER_NAME)"},
      {"help", "", "show this command's help", 'h'},
  };
  return kFlags;
}

const std::vector<FlagSpec>& EmissionFlags() {
  static const std::vector<FlagSpec> kFlags = {
      {"group", "NAME=SCALE|NAME=R,G,B",
       "scale an emitter group or luminaire circuit (names not given are off)", 0, true},
      {"circuit", "NAME=LEVEL|NAME=R,G,B",
       "dim a luminaire circuit (or emitter group: one namespace; names not given are off)", 0,
       true},
      {"emission", "FILE.csv",
       "dense emission: lines patch,r,g,b in lm/m^2 (others emit 0, luminaires off)"},
  };
  return kFlags;
}

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? "" : v;
}

// A failure and the exit code it maps to.
struct Failure {
  Status status;
  int exit_code;
};

Failure LocalFailure(Status s) { return {std::move(s), kExitLocalFile}; }

Failure ServerFailure(Status s) {
  int code = kExitFailed;
  switch (s.code()) {
    case StatusCode::kNotFound:
      code = kExitNotFound;
      break;
    case StatusCode::kUnavailable:
    case StatusCode::kDeadlineExceeded:
      code = kExitUnreachable;
      break;
    case StatusCode::kUnauthenticated:
    case StatusCode::kPermissionDenied:
      code = kExitAuth;
      break;
    default:
      break;
  }
  return {std::move(s), code};
}

struct Context {
  Args args;
  std::string server;
  std::unique_ptr<client::Client> client;
};

StatusOr<std::string> ReadTokenFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFoundError("cannot read token file " + path + ": " + std::strerror(errno));
  std::stringstream ss;
  ss << in.rdbuf();
  std::string t = ss.str();
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.pop_back();
  std::size_t b = 0;
  while (b < t.size() && std::isspace(static_cast<unsigned char>(t[b]))) ++b;
  t.erase(0, b);
  if (t.empty()) return InvalidArgumentError("token file " + path + " is empty");
  return t;
}

StatusOr<std::string> ReadFile(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot read " + what + " " + path + ": " + std::strerror(errno));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Connects as the global flags and environment say.
std::optional<Failure> Connect(Context* ctx) {
  client::ConnectOptions o;
  o.address = ctx->args.Get("server", Env("RELIGHT_SERVER"));
  if (o.address.empty()) o.address = "127.0.0.1:50051";
  ctx->server = o.address;
  const std::string token_file = ctx->args.Get("token-file", Env("RELIGHT_TOKEN_FILE"));
  if (!token_file.empty()) {
    StatusOr<std::string> token = ReadTokenFile(token_file);
    if (!token.ok()) return LocalFailure(token.status());
    o.token = *token;
  }
  const std::string ca = ctx->args.Get("tls-ca", Env("RELIGHT_TLS_CA"));
  o.tls = ctx->args.Has("tls") || Env("RELIGHT_TLS") == "1" || !ca.empty();
  if (!ca.empty()) {
    StatusOr<std::string> pem = ReadFile(ca, "TLS roots");
    if (!pem.ok()) return LocalFailure(pem.status());
    o.root_cert_pem = *pem;
  }
  o.tls_server_name = ctx->args.Get("tls-server-name", Env("RELIGHT_TLS_SERVER_NAME"));
  ctx->client = client::Client::Connect(o);
  return std::nullopt;
}

int Report(const Context& ctx, const Failure& f) {
  std::fprintf(stderr, "relight: %s\n", f.status.message().c_str());
  switch (f.exit_code) {
    case kExitUnreachable:
      std::fprintf(stderr, "relight: is relightd running at %s? (set --server or RELIGHT_SERVER)\n",
                   ctx.server.c_str());
      break;
    case kExitAuth:
      std::fprintf(
          stderr,
          "relight: the server wants a valid token: --token-file FILE or RELIGHT_TOKEN_FILE\n");
      break;
    default:
      break;
  }
  return f.exit_code;
}

// ------------------------------------------------------------ helpers --

// The scene, which must be READY to relight.
StatusOr<v1::SceneStatus> ReadyScene(client::Client& c, const std::string& id) {
  RELIGHT_ASSIGN_OR_RETURN(v1::SceneStatus st, c.GetScene(id));
  if (st.state() == v1::FAILED)
    return FailedPreconditionError("scene " + id + " FAILED: " + st.failure());
  if (st.state() != v1::READY) {
    return FailedPreconditionError("scene " + id + " is " + StateText(st) +
                                   "; wait with `relight watch " + id + "`");
  }
  return st;
}

// Watches the scene with a progress bar until READY or FAILED.
std::optional<Failure> WatchWithProgress(client::Client& c, const std::string& id) {
  ProgressBar bar(stderr);
  StatusOr<v1::SceneStatus> st = c.WaitReady(id, [&](const v1::SceneStatus& s) { bar.Update(s); });
  bar.Done();
  if (!st.ok()) {
    Failure f = ServerFailure(st.status());
    if (st.status().code() == StatusCode::kFailedPrecondition) f.exit_code = kExitFailed;
    return f;
  }
  std::fprintf(stderr, "READY: %u patches in %.1f s (form factors %.1f s, factoring %.1f s)\n",
               st->num_patches(), st->timings().total_s(), st->timings().form_factors_s(),
               st->timings().factoring_s());
  return std::nullopt;
}

struct Relit {
  v1::SceneStatus scene;
  client::Patches patches;
  std::vector<float> radiosity;
  std::vector<float> vertex_radiosity;
  // With incident: RelightResponse.incident, incident_lux, incident_lux_direct.
  std::vector<float> incident, incident_lux, incident_lux_direct;
  // RelightResponse.calculations, one per name asked for.
  std::vector<v1::CalcResult> calculations;
};

// What to emit: --group and --circuit levels, an --emission file, or none
// (the scene's own emission and every luminaire at nominal).
EmissionChoice EmissionFromFlags(const Args& args) {
  return {args.GetAll("group"), args.GetAll("circuit"), args.Get("emission")};
}

// The server's array of `per_patch` values per patch, checked: a short or
// missing array is a server bug (or a server older than the field), never
// padded.
StatusOr<std::vector<float>> PerPatch(const google::protobuf::RepeatedField<float>& values,
                                      int per_patch, int num_patches, const char* what) {
  const auto want = static_cast<std::size_t>(per_patch) * static_cast<std::size_t>(num_patches);
  if (static_cast<std::size_t>(values.size()) != want) {
    return DataLossError("the server sent " + std::to_string(values.size()) + " " + what +
                         " values for " + std::to_string(num_patches) + " patches" +
                         (values.empty() ? " (is relightd older than the luminaire API?)" : ""));
  }
  return std::vector<float>(values.begin(), values.end());
}

// One relight of a READY scene. A bad --group or --circuit is a usage error,
// a bad --emission file a local one, the rest the server's. With `incident`,
// each patch's incident illuminance comes back too; with `calculations`,
// the illuminance at those calculation objects.
std::optional<Failure> RelightOnce(Context& ctx, const std::string& id,
                                   const EmissionChoice& emission, bool per_vertex, bool incident,
                                   Relit* r, const std::vector<std::string>& calculations = {}) {
  if ((!emission.groups.empty() || !emission.circuits.empty()) && !emission.csv.empty()) {
    return Failure{
        InvalidArgumentError(std::string(emission.groups.empty() ? "--circuit" : "--group") +
                             " and --emission cannot be combined (use one or the other)"),
        kExitUsage};
  }
  StatusOr<v1::SceneStatus> scene = ReadyScene(*ctx.client, id);
  if (!scene.ok()) return ServerFailure(scene.status());
  r->scene = std::move(*scene);
  StatusOr<client::Patches> patches = ctx.client->FetchPatches(id);
  if (!patches.ok()) return ServerFailure(patches.status());
  r->patches = std::move(*patches);
  v1::RelightRequest req;
  req.set_scene_id(id);
  req.set_encoding(v1::FLOAT_LE_BYTES);
  req.set_per_vertex(per_vertex);
  req.set_incident(incident);
  for (const std::string& name : calculations) req.add_calculations(name);
  if (Status s = SetEmission(emission, r->patches.num_patches, &req); !s.ok()) {
    return Failure{s, emission.csv.empty() ? kExitUsage : kExitLocalFile};
  }
  const auto t0 = Clock::now();
  StatusOr<v1::RelightResponse> resp = ctx.client->Solve(req, std::chrono::seconds(120));
  if (!resp.ok()) return ServerFailure(resp.status());
  const std::string layout =
      resp->layout_version() == 0 ? "" : ", layout v" + std::to_string(resp->layout_version());
  std::fprintf(stderr, "relit %s (%d patches%s) in %.1f ms (server %.2f ms, %s)\n", id.c_str(),
               r->patches.num_patches, layout.c_str(), MsSince(t0), resp->server_ms(),
               v1::SolvePath_Name(resp->path()).c_str());
  r->radiosity = client::Radiosity(*resp);
  r->vertex_radiosity.assign(resp->vertex_radiosity().begin(), resp->vertex_radiosity().end());
  if (r->radiosity.size() != 3 * static_cast<std::size_t>(r->patches.num_patches)) {
    return ServerFailure(DataLossError("the server sent " + std::to_string(r->radiosity.size()) +
                                       " radiosity values for " +
                                       std::to_string(r->patches.num_patches) + " patches"));
  }
  if (incident) {
    const int n = r->patches.num_patches;
    StatusOr<std::vector<float>> h = PerPatch(resp->incident(), 3, n, "incident");
    if (!h.ok()) return ServerFailure(h.status());
    StatusOr<std::vector<float>> lux = PerPatch(resp->incident_lux(), 1, n, "incident_lux");
    if (!lux.ok()) return ServerFailure(lux.status());
    StatusOr<std::vector<float>> direct =
        PerPatch(resp->incident_lux_direct(), 1, n, "incident_lux_direct");
    if (!direct.ok()) return ServerFailure(direct.status());
    r->incident = std::move(*h);
    r->incident_lux = std::move(*lux);
    r->incident_lux_direct = std::move(*direct);
  }
  if (resp->calculations_size() != static_cast<int>(calculations.size())) {
    return ServerFailure(DataLossError(
        "the server sent " + std::to_string(resp->calculations_size()) +
        " calculation results for " + std::to_string(calculations.size()) + " objects" +
        (resp->calculations().empty() ? " (is relightd older than the calculation API?)" : "")));
  }
  r->calculations.assign(resp->calculations().begin(), resp->calculations().end());
  return std::nullopt;
}

// Replaces the scene's whole layout with `luminaires` and reports the
// update on standard error.
std::optional<Failure> ApplyLayout(Context& ctx, const std::string& id,
                                   const std::vector<v1::Luminaire>& luminaires) {
  v1::UpdateLayoutRequest req;
  req.set_scene_id(id);
  req.set_replace(true);
  for (const v1::Luminaire& l : luminaires) *req.add_luminaires() = l;
  const auto t0 = Clock::now();
  StatusOr<v1::LayoutStatus> layout = ctx.client->UpdateLayout(req);
  if (!layout.ok()) return ServerFailure(layout.status());
  std::fprintf(stderr, "%s\n", LayoutUpdateLine(*layout, MsSince(t0)).c_str());
  return std::nullopt;
}

// The scene's calculation object `name` (with every point's position,
// normal, area and cell when include_points), or NOT_FOUND naming it.
StatusOr<v1::CalcObjectStatus> FindCalculation(client::Client& c, const std::string& id,
                                               const std::string& name, bool include_points) {
  RELIGHT_ASSIGN_OR_RETURN(v1::CalculationsStatus all, c.GetCalculations(id, include_points));
  for (const v1::CalcObjectStatus& o : all.objects()) {
    if (o.object().name() == name) return o;
  }
  return NotFoundError("scene " + id + " has no calculation object \"" + name +
                       "\" (`relight grid " + id + " list` lists them)");
}

std::string LowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext;
}

// Each coordinate is parsed as a float: the range and rounding the camera
// flags have always had.
StatusOr<Vec3> ParseVec3(const std::string& text, const std::string& what) {
  const std::vector<std::string> parts = SplitCommas(text);
  std::optional<float> v[3];
  bool ok = parts.size() == 3;
  for (std::size_t k = 0; ok && k < 3; ++k) ok = (v[k] = ParseFloat(parts[k])).has_value();
  if (!ok) return InvalidArgumentError(what + " \"" + text + "\": expected X,Y,Z");
  return Vec3{*v[0], *v[1], *v[2]};
}

bool LooksLikeCornellBox(const v1::SceneStatus& scene) {
  std::string name = scene.name();
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name.find("cornell") != std::string::npos;
}

// The camera from --camera/--up or --view (cornell, front, top); by default
// the Cornell box's published camera for a scene named like it, else front.
StatusOr<client::Camera> CameraFromFlags(const Args& args, const Relit& r) {
  if (args.Has("camera")) {
    const std::vector<std::string> parts = SplitCommas(args.Get("camera"));
    if (parts.size() != 6 && parts.size() != 7) {
      return InvalidArgumentError("--camera " + args.Get("camera") +
                                  ": expected EX,EY,EZ,TX,TY,TZ[,FOV_DEG]");
    }
    client::Camera c;
    RELIGHT_ASSIGN_OR_RETURN(c.eye,
                             ParseVec3(parts[0] + "," + parts[1] + "," + parts[2], "--camera eye"));
    RELIGHT_ASSIGN_OR_RETURN(
        c.target, ParseVec3(parts[3] + "," + parts[4] + "," + parts[5], "--camera target"));
    if (parts.size() == 7) {
      const std::optional<float> fov = ParseFloat(parts[6]);
      if (!fov || !(*fov > 0 && *fov < 179)) {
        return InvalidArgumentError("--camera field of view " + parts[6] +
                                    ": expected degrees in (0, 179)");
      }
      c.vertical_fov_deg = *fov;
    }
    if (args.Has("up")) {
      RELIGHT_ASSIGN_OR_RETURN(c.up, ParseVec3(args.Get("up"), "--up"));
    }
    return c;
  }
  std::string view = args.Get("view", LooksLikeCornellBox(r.scene) ? "cornell" : "front");
  if (view == "cornell") return client::CornellBoxCamera();
  if (view == "front") return client::FramingCamera(r.patches);
  if (view == "top") return client::FramingCamera(r.patches, {0, 1, 0}, {0, 0, 1});
  return InvalidArgumentError("--view " + view + ": expected cornell, front or top");
}

StatusOr<client::RenderOptions> RenderOptionsFromFlags(const Args& args) {
  client::RenderOptions o;
  RELIGHT_ASSIGN_OR_RETURN(o.width, args.GetInt("width", 512, 1, 16384));
  RELIGHT_ASSIGN_OR_RETURN(o.height, args.GetInt("height", o.width, 1, 16384));
  RELIGHT_ASSIGN_OR_RETURN(o.samples_per_axis, args.GetInt("samples", 2, 1, 16));
  o.smooth = !args.Has("flat");
  return o;
}

// A calculation object drawn over a render (render --grid).
struct GridOverlay {
  const v1::CalcObjectStatus* object = nullptr;  // with its points
  const v1::CalcResult* result = nullptr;        // checked against it
};

client::PlotStats PlotStatsOf(const v1::IlluminanceStats& s) {
  return {s.em(), s.emin(), s.emax(), s.u0()};
}

// Renders and writes a PNG, with the overlay's false colours, legend and
// statistics when given; returns the exposure used.
StatusOr<float> RenderPng(const Relit& r, const client::Camera& camera,
                          const client::RenderOptions& o, float exposure, const std::string& path,
                          const GridOverlay& overlay = {}) {
  const auto t0 = Clock::now();
  RELIGHT_ASSIGN_OR_RETURN(client::LinearImage img,
                           client::Render(r.patches, r.radiosity, r.vertex_radiosity, camera, o));
  if (exposure <= 0) exposure = client::AutoExposure(img);
  client::RgbImage picture;
  picture.width = img.width;
  picture.height = img.height;
  picture.rgb = client::ToneMap(img, exposure);
  if (overlay.object != nullptr) {
    const v1::CalcResult& c = *overlay.result;
    RELIGHT_ASSIGN_OR_RETURN(
        picture, client::OverlayIlluminance(
                     picture, img.depth, camera, *overlay.object,
                     std::span<const float>(c.lux().data(), static_cast<std::size_t>(c.lux_size())),
                     PlotStatsOf(c.stats()), overlay.object->object().name() + ": illuminance"));
  }
  RELIGHT_RETURN_IF_ERROR(client::WritePng(path, picture.width, picture.height, picture.rgb));
  std::fprintf(stderr, "wrote %s (%dx%d, exposure %.9g, %.0f ms)\n", path.c_str(), picture.width,
               picture.height, static_cast<double>(exposure), MsSince(t0));
  return exposure;
}

// Bad render options are usage errors, a picture that cannot be written a
// local-file one, anything else (Embree out of memory, ...) a failure.
Failure RenderFailure(const Status& s) {
  switch (s.code()) {
    case StatusCode::kInvalidArgument:
      return {s, kExitUsage};
    case StatusCode::kNotFound:
    case StatusCode::kUnavailable:
      return LocalFailure(s);
    default:
      return {s, kExitFailed};
  }
}

std::string FormatBytes(uint64_t b) {
  char buf[32];
  if (b >= (1ull << 30))
    std::snprintf(buf, sizeof buf, "%.1f GiB", double(b) / double(1ull << 30));
  else if (b >= (1ull << 20))
    std::snprintf(buf, sizeof buf, "%.1f MiB", double(b) / double(1ull << 20));
  else if (b >= 1024)
    std::snprintf(buf, sizeof buf, "%.1f KiB", double(b) / 1024);
  else
    std::snprintf(buf, sizeof buf, "%llu B", static_cast<unsigned long long>(b));
  return buf;
}

std::string FormatTime(int64_t unix_ms) {
  if (unix_ms <= 0) return "-";
  const std::time_t t = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%SZ", &tm);
  return buf;
}

// ----------------------------------------------------------- commands --

struct Command {
  std::string name;
  std::string summary;      // one line, for `relight help`
  std::string synopsis;     // after "relight NAME"
  std::string description;  // a paragraph
  std::vector<FlagSpec> flags;
  int min_positional = 0, max_positional = 0;
  std::function<int(Context&)> run;
};

int Upload(Context& ctx) {
  const std::string path = ctx.args.positional[0];
  client::ObjImportOptions obj;
  if (ctx.args.Has("units")) {
    StatusOr<client::LengthUnit> unit = client::ParseLengthUnit(ctx.args.Get("units"));
    if (!unit.ok()) return Report(ctx, {unit.status(), kExitUsage});
    obj.unit = *unit;
  }
  if (ctx.args.Has("groups")) obj.groups_path = ctx.args.Get("groups");
  const std::string naming = ctx.args.Get("surfaces", "material");
  if (naming == "group")
    obj.naming = client::SurfaceNaming::kGroup;
  else if (naming != "material") {
    return Report(ctx,
                  {InvalidArgumentError("--surfaces " + naming + ": expected material or group"),
                   kExitUsage});
  }
  StatusOr<LoadedScene> loaded = LoadScene(path, obj);
  if (!loaded.ok()) return Report(ctx, LocalFailure(loaded.status()));
  // The layout is read before anything is sent: a typo in it costs no upload.
  std::optional<std::vector<v1::Luminaire>> luminaires;
  Vec3 layout_up = loaded->up;
  if (ctx.args.Has("up")) {
    StatusOr<Vec3> given = ParseUpAxis(ctx.args.Get("up"));
    if (!given.ok()) return Report(ctx, {given.status(), kExitUsage});
    layout_up = *given;
  }
  if (ctx.args.Has("luminaires")) {
    StatusOr<std::vector<v1::Luminaire>> read =
        client::ReadLayoutFile(ctx.args.Get("luminaires"), layout_up);
    if (!read.ok()) return Report(ctx, LocalFailure(read.status()));
    luminaires = std::move(*read);
  }
  for (const std::string& note : loaded->notes) std::fprintf(stderr, "%s\n", note.c_str());

  client::UploadOptions o;
  o.name = ctx.args.Get("name", loaded->default_name);
  if (ctx.args.Has("max-edge") && ctx.args.Has("patches")) {
    return Report(
        ctx, {InvalidArgumentError("--max-edge and --patches cannot be combined"), kExitUsage});
  }
  if (ctx.args.Has("max-edge")) {
    StatusOr<double> m = ctx.args.GetDouble("max-edge", 0, 1e-6, 1e6);
    if (!m.ok()) return Report(ctx, {m.status(), kExitUsage});
    o.meshing.set_max_edge_m(static_cast<float>(*m));
  }
  if (ctx.args.Has("patches")) {
    StatusOr<int> n = ctx.args.GetInt("patches", 0, 1, 1 << 30);
    if (!n.ok()) return Report(ctx, {n.status(), kExitUsage});
    o.meshing.set_target_patches(static_cast<uint32_t>(*n));
  }
  const std::string quality = ctx.args.Get("quality", "normal");
  if (quality == "draft") {
    o.quality.set_visibility_grid(2);
    o.quality.set_near_points(2);
  } else if (quality == "high") {
    o.quality.set_visibility_grid(5);
    o.quality.set_near_points(6);
  } else if (quality != "normal") {
    return Report(
        ctx, {InvalidArgumentError("--quality " + quality + ": expected draft, normal or high"),
              kExitUsage});
  }
  o.quality.set_double_precision(ctx.args.Has("double"));

  const client::SceneData& scene = loaded->scene;
  std::fprintf(stderr, "uploading %s: %zu surfaces, %zu faces, %zu vertices to %s\n",
               o.name.c_str(), scene.surfaces.size(), scene.faces.size() / 5,
               scene.vertices.size() / 3, ctx.server.c_str());
  StatusOr<v1::UploadSceneResponse> up = ctx.client->Upload(scene, o);
  if (!up.ok()) return Report(ctx, ServerFailure(up.status()));
  std::fprintf(stderr, "scene %s: %u patches, %s%s\n", up->scene_id().c_str(), up->num_patches(),
               v1::SceneState_Name(up->state()).c_str(), up->cache_hit() ? " (cache hit)" : "");
  // A layout needs a READY scene, so --luminaires waits too.
  if ((ctx.args.Has("wait") || luminaires) && up->state() != v1::READY) {
    if (auto f = WatchWithProgress(*ctx.client, up->scene_id())) {
      std::printf("%s\n", up->scene_id().c_str());
      return Report(ctx, *f);
    }
  }
  if (luminaires) {
    if (auto f = ApplyLayout(ctx, up->scene_id(), *luminaires)) {
      std::printf("%s\n", up->scene_id().c_str());
      return Report(ctx, *f);
    }
  }
  std::printf("%s\n", up->scene_id().c_str());
  return kExitOk;
}

int List(Context& ctx) {
  StatusOr<std::vector<v1::SceneStatus>> scenes = ctx.client->ListScenes();
  if (!scenes.ok()) return Report(ctx, ServerFailure(scenes.status()));
  std::printf("%-40s  %-20s  %-16s  %8s  %10s  %-8s  %s\n", "SCENE", "NAME", "STATE", "PATCHES",
              "FACTOR", "RESIDENT", "CREATED");
  for (const v1::SceneStatus& s : *scenes) {
    std::printf("%-40s  %-20s  %-16s  %8u  %10s  %-8s  %s\n", s.scene_id().c_str(),
                s.name().substr(0, 20).c_str(), StateText(s).substr(0, 16).c_str(), s.num_patches(),
                FormatBytes(s.factor_bytes()).c_str(), s.resident() ? "yes" : "no",
                FormatTime(s.created_unix_ms()).c_str());
  }
  return kExitOk;
}

int StatusCmd(Context& ctx) {
  StatusOr<v1::SceneStatus> st = ctx.client->GetScene(ctx.args.positional[0]);
  if (!st.ok()) return Report(ctx, ServerFailure(st.status()));
  const v1::SceneStatus& s = *st;
  std::string groups;
  for (const std::string& g : s.emitter_groups()) groups += (groups.empty() ? "" : ", ") + g;
  std::printf("scene:          %s\nname:           %s\nstate:          %s\n", s.scene_id().c_str(),
              s.name().c_str(), StateText(s).c_str());
  if (s.state() != v1::READY && s.state() != v1::FAILED && s.eta_s() >= 0) {
    std::printf("eta:            %.0f s\n", s.eta_s());
  }
  std::printf("patches:        %u\nsurfaces:       %u\nemitter groups: %s\n", s.num_patches(),
              s.num_surfaces(), groups.empty() ? "(none)" : groups.c_str());
  if (s.layout_version() != 0) {
    std::printf("luminaires:     %u (layout v%llu)\n", s.num_luminaires(),
                static_cast<unsigned long long>(s.layout_version()));
  }
  std::printf("factor:         %s%s\n", FormatBytes(s.factor_bytes()).c_str(),
              s.resident() ? " (in memory)" : " (on disk, loaded on demand)");
  if (s.has_energy_balance()) {
    std::printf("energy balance: %.4f %.4f %.4f (absorbed / emitted, 1 when nothing escapes)\n",
                s.energy_balance().r(), s.energy_balance().g(), s.energy_balance().b());
  }
  std::printf("timings:        form factors %.2f s, factoring %.2f s, total %.2f s\n",
              s.timings().form_factors_s(), s.timings().factoring_s(), s.timings().total_s());
  std::printf("created:        %s\n", FormatTime(s.created_unix_ms()).c_str());
  return kExitOk;
}

int Watch(Context& ctx) {
  if (auto f = WatchWithProgress(*ctx.client, ctx.args.positional[0])) return Report(ctx, *f);
  return kExitOk;
}

int Delete(Context& ctx) {
  const std::string& id = ctx.args.positional[0];
  StatusOr<bool> existed = ctx.client->DeleteScene(id);
  if (!existed.ok()) return Report(ctx, ServerFailure(existed.status()));
  if (!*existed) return Report(ctx, {NotFoundError("no scene " + id), kExitNotFound});
  std::fprintf(stderr, "deleted %s\n", id.c_str());
  return kExitOk;
}

int Solve(Context& ctx) {
  const std::string out = ctx.args.Get("output");
  if (out.empty())
    return Report(ctx,
                  {InvalidArgumentError(
                       "solve needs -o OUT (.csv, .json, .ply, or - for CSV on standard output)"),
                   kExitUsage});
  StatusOr<ResultFormat> format = ResultFormatOf(out);
  if (!format.ok()) return Report(ctx, {format.status(), kExitUsage});
  StatusOr<double> exposure = ctx.args.GetDouble("exposure", 0, 0, 1e30);
  if (!exposure.ok()) return Report(ctx, {exposure.status(), kExitUsage});
  const std::string& id = ctx.args.positional[0];
  Relit r;
  if (auto f = RelightOnce(ctx, id, EmissionFromFlags(ctx.args), *format == ResultFormat::kPly,
                           /*incident=*/true, &r)) {
    return Report(ctx, *f);
  }
  Results results;
  results.scene_id = id;
  results.patches = &r.patches;
  results.radiosity = r.radiosity;
  results.vertex_radiosity = r.vertex_radiosity;
  results.exposure = static_cast<float>(*exposure);
  results.incident = r.incident;
  results.incident_lux = r.incident_lux;
  results.incident_lux_direct = r.incident_lux_direct;
  Status s = WriteResults(out, results);
  if (!s.ok()) return Report(ctx, LocalFailure(s));
  if (out != "-") std::fprintf(stderr, "wrote %s\n", out.c_str());
  return kExitOk;
}

int RenderCmd(Context& ctx) {
  const std::string out = ctx.args.Get("output");
  if (out.empty())
    return Report(ctx, {InvalidArgumentError("render needs -o OUT.png"), kExitUsage});
  StatusOr<client::RenderOptions> options = RenderOptionsFromFlags(ctx.args);
  if (!options.ok()) return Report(ctx, {options.status(), kExitUsage});
  StatusOr<double> exposure = ctx.args.GetDouble("exposure", 0, 0, 1e30);
  if (!exposure.ok()) return Report(ctx, {exposure.status(), kExitUsage});
  // The camera flags are checked before anything is asked of the server
  // (with no patches yet, the default views are placeholders).
  if (StatusOr<client::Camera> check = CameraFromFlags(ctx.args, Relit{}); !check.ok()) {
    return Report(ctx, {check.status(), kExitUsage});
  }
  const std::string& id = ctx.args.positional[0];
  // --grid: the object and its points first, so an unknown name costs no relight.
  std::optional<v1::CalcObjectStatus> grid;
  std::vector<std::string> calculations;
  if (ctx.args.Has("grid")) {
    StatusOr<v1::SceneStatus> scene = ReadyScene(*ctx.client, id);
    if (!scene.ok()) return Report(ctx, ServerFailure(scene.status()));
    StatusOr<v1::CalcObjectStatus> found =
        FindCalculation(*ctx.client, id, ctx.args.Get("grid"), /*include_points=*/true);
    if (!found.ok()) return Report(ctx, ServerFailure(found.status()));
    grid = std::move(*found);
    calculations.push_back(grid->object().name());
  }
  Relit r;
  if (auto f = RelightOnce(ctx, id, EmissionFromFlags(ctx.args), options->smooth,
                           /*incident=*/false, &r, calculations)) {
    return Report(ctx, *f);
  }
  GridOverlay overlay;
  if (grid) {
    const v1::CalcResult& c = r.calculations[0];
    if (Status s = CheckCalcResult(c, grid->object().name(), grid->positions_m_size() / 3,
                                   /*rgb=*/false);
        !s.ok()) {
      return Report(ctx, ServerFailure(s));
    }
    overlay = {&*grid, &c};
  }
  StatusOr<client::Camera> camera = CameraFromFlags(ctx.args, r);
  if (!camera.ok()) return Report(ctx, {camera.status(), kExitUsage});
  StatusOr<float> used =
      RenderPng(r, *camera, *options, static_cast<float>(*exposure), out, overlay);
  if (!used.ok()) return Report(ctx, RenderFailure(used.status()));
  if (grid) std::printf("%s\n", StatsLine(r.calculations[0].stats()).c_str());
  return kExitOk;
}

// The illuminance at a point file's points or a stored grid's, to CSV (or,
// for a grid, a false-colour PNG); the statistics on stdout's last line.
int Illuminance(Context& ctx) {
  const bool by_points = ctx.args.Has("points"), by_grid = ctx.args.Has("grid");
  if (by_points == by_grid) {
    return Report(ctx, {InvalidArgumentError("illuminance needs one of --points POINTS.csv and "
                                             "--grid NAME"),
                        kExitUsage});
  }
  const std::string out = ctx.args.Get("output");
  const std::string ext = LowerExtension(out);
  const bool png = ext == ".png";
  if (out.empty() || !(ext == ".csv" || (by_grid && png))) {
    const std::string want = by_grid ? "OUT.csv or OUT.png" : "OUT.csv";
    return Report(ctx,
                  {InvalidArgumentError(out.empty() ? "illuminance needs -o " + want
                                                    : "-o " + out + ": expected " + want +
                                                          (png ? " (a PNG needs --grid)" : "")),
                   kExitUsage});
  }
  v1::RelightRequest req;
  // Levels are checked before anything is read or sent; none: `own`.
  if (Status s = SetEmission(
          EmissionChoice{ctx.args.GetAll("group"), ctx.args.GetAll("circuit"), ""}, 0, &req);
      !s.ok()) {
    return Report(ctx, {s, kExitUsage});
  }
  v1::PointSet points;
  if (by_points) {
    StatusOr<v1::PointSet> read = client::ReadPointsFile(ctx.args.Get("points"));
    if (!read.ok()) return Report(ctx, LocalFailure(read.status()));
    points = std::move(*read);
  }
  const std::string& id = ctx.args.positional[0];
  StatusOr<v1::SceneStatus> scene = ReadyScene(*ctx.client, id);
  if (!scene.ok()) return Report(ctx, ServerFailure(scene.status()));

  std::string name;
  v1::CalcObjectStatus object;  // --grid: with its points
  if (by_points) {
    name = client::PointSetName(points);
    const int n = points.positions_m_size() / 3;
    StatusOr<v1::CalculationsStatus> all = ctx.client->GetCalculations(id);
    if (!all.ok()) return Report(ctx, ServerFailure(all.status()));
    const bool stored =
        std::any_of(all->objects().begin(), all->objects().end(),
                    [&](const v1::CalcObjectStatus& o) { return o.object().name() == name; });
    if (stored) {
      std::fprintf(stderr, "%s: %d points, precomputed before\n", name.c_str(), n);
    } else {
      v1::UpdateCalculationsRequest put;
      put.set_scene_id(id);
      v1::CalcObject* o = put.add_put();
      o->set_name(name);
      *o->mutable_points() = points;
      const auto t0 = Clock::now();
      StatusOr<v1::CalculationsStatus> done = ctx.client->UpdateCalculations(put);
      if (!done.ok()) return Report(ctx, ServerFailure(done.status()));
      const auto it =
          std::find_if(done->objects().begin(), done->objects().end(),
                       [&](const v1::CalcObjectStatus& s) { return s.object().name() == name; });
      if (it == done->objects().end()) {
        return Report(ctx, ServerFailure(DataLossError("the server's answer lacks " + name)));
      }
      std::fprintf(stderr,
                   "%s: %d points precomputed in %.1f ms (server: gather %.3f s, direct %.3f s, "
                   "%llu pairs)\n",
                   name.c_str(), n, MsSince(t0), it->gather_s(), it->direct_s(),
                   static_cast<unsigned long long>(it->pairs()));
    }
  } else {
    name = ctx.args.Get("grid");
    StatusOr<v1::CalcObjectStatus> found =
        FindCalculation(*ctx.client, id, name, /*include_points=*/true);
    if (!found.ok()) return Report(ctx, ServerFailure(found.status()));
    object = std::move(*found);
    if (object.positions_m_size() != 3 * static_cast<int>(object.num_points())) {
      return Report(ctx, ServerFailure(DataLossError(
                             "the server sent " + std::to_string(object.positions_m_size()) +
                             " coordinates for the " + std::to_string(object.num_points()) +
                             " points of " + name)));
    }
    if (png && (object.nu() == 0 || object.nv() == 0)) {
      return Report(ctx, {InvalidArgumentError(name + " is a point set, not a grid: a PNG needs "
                                                      "a grid's cells (write OUT.csv)"),
                          kExitUsage});
    }
  }
  const google::protobuf::RepeatedField<double>& positions =
      by_points ? points.positions_m() : object.positions_m();
  const int n = positions.size() / 3;

  req.set_scene_id(id);
  req.set_encoding(v1::FLOAT_LE_BYTES);
  req.add_patch_subset(0);  // the radiosity is not wanted: one patch's, not every one's
  req.add_calculations(name);
  req.set_calculations_rgb(true);  // the CSV's e_r, e_g, e_b
  const auto t0 = Clock::now();
  StatusOr<v1::RelightResponse> resp = ctx.client->Solve(req, std::chrono::seconds(120));
  if (!resp.ok()) return Report(ctx, ServerFailure(resp.status()));
  std::fprintf(stderr, "relit %s at %s (%d points) in %.1f ms (server %.2f ms, %s)\n", id.c_str(),
               name.c_str(), n, MsSince(t0), resp->server_ms(),
               v1::SolvePath_Name(resp->path()).c_str());
  if (resp->calculations_size() != 1) {
    return Report(
        ctx, ServerFailure(DataLossError(
                 "the server sent " + std::to_string(resp->calculations_size()) +
                 " calculation results for 1 object" +
                 (resp->calculations().empty() ? " (is relightd older than the calculation API?)"
                                               : ""))));
  }
  const v1::CalcResult& result = resp->calculations(0);
  if (Status s = CheckCalcResult(result, name, n, /*rgb=*/true); !s.ok())
    return Report(ctx, ServerFailure(s));
  if (png) {
    StatusOr<client::GridValues> values = client::GridValuesOf(
        object,
        std::span<const float>(result.lux().data(), static_cast<std::size_t>(result.lux_size())));
    if (!values.ok()) return Report(ctx, ServerFailure(values.status()));
    StatusOr<client::RgbImage> plot =
        client::IlluminancePlot(*values, PlotStatsOf(result.stats()), name + ": illuminance");
    if (!plot.ok()) return Report(ctx, {plot.status(), kExitFailed});
    if (Status s = client::WritePng(out, plot->width, plot->height, plot->rgb); !s.ok()) {
      return Report(ctx, LocalFailure(s));
    }
    const client::PlotLayout layout =
        client::LayoutFor(values->nu, values->nv, client::StatsText(PlotStatsOf(result.stats())));
    std::fprintf(stderr, "wrote %s (%dx%d, %d x %d cells of %d px)\n", out.c_str(), plot->width,
                 plot->height, values->nu, values->nv, layout.cell_px);
  } else {
    if (Status s = WriteIlluminanceCsv(
            out,
            std::span<const double>(positions.data(), static_cast<std::size_t>(positions.size())),
            result);
        !s.ok()) {
      return Report(ctx, LocalFailure(s));
    }
    std::fprintf(stderr, "wrote %s (%d points)\n", out.c_str(), n);
  }
  std::printf("%s\n", StatsLine(result.stats()).c_str());
  return kExitOk;
}

// The scene's calculation grids: add a work plane, list, remove.
int Grid(Context& ctx) {
  const std::string& id = ctx.args.positional[0];
  const std::string& action = ctx.args.positional[1];
  auto usage = [&](const std::string& what) {
    return Report(ctx, {InvalidArgumentError(what), kExitUsage});
  };
  if (action == "list") {
    for (const char* flag : {"workplane", "area", "spacing", "name", "up"}) {
      if (ctx.args.Has(flag)) return usage(std::string("grid list takes no --") + flag);
    }
    StatusOr<v1::CalculationsStatus> all = ctx.client->GetCalculations(id);
    if (!all.ok()) return Report(ctx, ServerFailure(all.status()));
    std::printf("%s", CalculationsTable(*all).c_str());
    return kExitOk;
  }
  if (action != "add" && action != "remove") {
    return usage("grid " + action + ": expected add, list or remove");
  }
  const std::string name = ctx.args.Get("name");
  if (name.empty()) return usage("grid " + action + " needs --name NAME");
  v1::UpdateCalculationsRequest req;
  req.set_scene_id(id);
  if (action == "remove") {
    for (const char* flag : {"workplane", "area", "spacing", "up"}) {
      if (ctx.args.Has(flag)) return usage(std::string("grid remove takes no --") + flag);
    }
    req.add_remove(name);
  } else {
    if (!ctx.args.Has("workplane")) return usage("grid add needs --workplane HEIGHT");
    StatusOr<double> height = ctx.args.GetDouble("workplane", 0, -1e6, 1e6);
    if (!height.ok()) return usage(height.status().message());
    StatusOr<v1::UpAxis> up = ParseWorkPlaneUp(ctx.args.Get("up", "z"));
    if (!up.ok()) return usage(up.status().message());
    StatusOr<double> spacing = ctx.args.GetDouble("spacing", 0, 1e-6, 1e6);
    if (!spacing.ok()) return usage(spacing.status().message());
    v1::CalcObject* o = req.add_put();
    o->set_name(name);
    o->set_spacing_m(*spacing);
    v1::WorkPlane* w = o->mutable_workplane();
    w->set_height_m(*height);
    w->set_up(*up);
    if (ctx.args.Has("area")) {
      StatusOr<std::vector<double>> area = ParseArea(ctx.args.Get("area"), *up);
      if (!area.ok()) return usage(area.status().message());
      for (double v : *area) w->add_area(v);
    }
  }
  StatusOr<v1::SceneStatus> scene = ReadyScene(*ctx.client, id);
  if (!scene.ok()) return Report(ctx, ServerFailure(scene.status()));
  const auto t0 = Clock::now();
  StatusOr<v1::CalculationsStatus> done = ctx.client->UpdateCalculations(req);
  if (!done.ok()) return Report(ctx, ServerFailure(done.status()));
  if (action == "remove") {
    std::fprintf(stderr, "removed %s from %s\n", name.c_str(), id.c_str());
    return kExitOk;
  }
  StatusOr<std::string> line = GridAddLine(*done, name, MsSince(t0));
  if (!line.ok()) return Report(ctx, ServerFailure(DataLossError(line.status().message())));
  std::printf("%s\n", line->c_str());
  return kExitOk;
}

int Luminaires(Context& ctx) {
  const std::string& id = ctx.args.positional[0];
  if (ctx.args.positional.size() == 1) {
    StatusOr<v1::LayoutStatus> layout = ctx.client->GetLayout(id);
    if (!layout.ok()) return Report(ctx, ServerFailure(layout.status()));
    std::printf("%s", LayoutTable(*layout).c_str());
    return kExitOk;
  }
  // The CLI does not know the scene's format here: z up unless --up says.
  StatusOr<Vec3> up = ParseUpAxis(ctx.args.Get("up", "z"));
  if (!up.ok()) return Report(ctx, {up.status(), kExitUsage});
  StatusOr<std::vector<v1::Luminaire>> luminaires =
      client::ReadLayoutFile(ctx.args.positional[1], *up);
  if (!luminaires.ok()) return Report(ctx, LocalFailure(luminaires.status()));
  StatusOr<v1::SceneStatus> scene = ReadyScene(*ctx.client, id);
  if (!scene.ok()) return Report(ctx, ServerFailure(scene.status()));
  if (auto f = ApplyLayout(ctx, id, *luminaires)) return Report(ctx, *f);
  return kExitOk;
}

int Demo(Context& ctx) {
  const std::string dir = ctx.args.Get("out-dir", "relight-demo");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    return Report(ctx,
                  LocalFailure(UnavailableError("cannot create " + dir + ": " + ec.message())));
  StatusOr<int> patches = ctx.args.GetInt("patches", 4000, 16, 20000);
  if (!patches.ok()) return Report(ctx, {patches.status(), kExitUsage});
  StatusOr<client::RenderOptions> options = RenderOptionsFromFlags(ctx.args);
  if (!options.ok()) return Report(ctx, {options.status(), kExitUsage});

  StatusOr<client::SceneData> scene = BuiltinCornellBox();
  if (!scene.ok()) return Report(ctx, {scene.status(), kExitFailed});
  client::UploadOptions o;
  o.name = "Cornell box";
  o.meshing.set_target_patches(static_cast<uint32_t>(*patches));
  std::fprintf(stderr, "relight demo: uploading the Cornell box (%d patches) to %s\n", *patches,
               ctx.server.c_str());
  StatusOr<v1::UploadSceneResponse> up = ctx.client->Upload(*scene, o);
  if (!up.ok()) return Report(ctx, ServerFailure(up.status()));
  const std::string id = up->scene_id();
  std::fprintf(stderr, "scene %s: %s%s\n", id.c_str(), v1::SceneState_Name(up->state()).c_str(),
               up->cache_hit() ? " (cache hit: factored before)" : "");
  if (up->state() != v1::READY) {
    if (auto f = WatchWithProgress(*ctx.client, id)) return Report(ctx, *f);
  }

  // Each setting is a relight of the one factor; all images share the
  // exposure of the first, so "dimmed" really is darker.
  struct Setting {
    const char* file;
    const char* what;
    std::vector<std::string> groups;
  };
  const std::vector<Setting> settings = {
      {"cornell_full.png", "the light at its full output", {}},
      {"cornell_dimmed.png", "dimmed to 25%", {"ceiling_light=0.25"}},
      {"cornell_warm.png", "a warm colour (1, 0.55, 0.25)", {"ceiling_light=1,0.55,0.25"}},
      {"cornell_cool.png", "a cool colour (0.35, 0.6, 1.4)", {"ceiling_light=0.35,0.6,1.4"}},
  };
  float exposure = 0;
  for (const Setting& s : settings) {
    std::fprintf(stderr, "%s:\n", s.what);
    Relit r;
    if (auto f = RelightOnce(ctx, id, EmissionChoice{s.groups, {}, ""}, options->smooth,
                             /*incident=*/false, &r)) {
      return Report(ctx, *f);
    }
    const std::string path = (std::filesystem::path(dir) / s.file).string();
    StatusOr<float> used = RenderPng(r, client::CornellBoxCamera(), *options, exposure, path);
    if (!used.ok()) return Report(ctx, RenderFailure(used.status()));
    exposure = *used;
  }
  std::fprintf(stderr,
               "relight demo: images in %s/; relight the same scene yourself with\n"
               "  relight render %s --group ceiling_light=0.5 -o half.png\n",
               dir.c_str(), id.c_str());
  std::printf("%s\n", id.c_str());
  return kExitOk;
}

std::vector<FlagSpec> Concat(std::vector<FlagSpec> a, const std::vector<FlagSpec>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

const std::vector<FlagSpec>& RenderFlags() {
  static const std::vector<FlagSpec> kFlags = {
      {"camera", "EX,EY,EZ,TX,TY,TZ[,FOV]",
       "eye and target in metres, vertical field of view in degrees (40)"},
      {"up", "X,Y,Z", "camera up direction with --camera (0,1,0)"},
      {"view", "NAME",
       "cornell (the Cornell box's published camera), front or top (framing the scene)"},
      {"exposure", "E", "radiance multiplier before tone mapping (default: automatic, printed)"},
      {"width", "PIXELS", "image width (512)"},
      {"height", "PIXELS", "image height (the width)"},
      {"samples", "S", "S x S rays per pixel (2)"},
      {"flat", "", "one colour per patch instead of smooth per-vertex shading"},
  };
  return kFlags;
}

const std::vector<Command>& Commands() {
  static const std::vector<Command> kCommands = {
      {"upload",
       "upload a scene file and print its id",
       "FILE [options]",
       "Uploads a scene (FILE.obj with its .mtl, FILE.scene, or builtin:cornell_box) and prints "
       "its id on the\n"
       "last line of standard output. The server meshes and factors it in the background; --wait "
       "shows a\n"
       "progress bar until it is READY (exit 0) or FAILED (exit 1). --luminaires LAYOUT.csv then "
       "replaces the\n"
       "scene's luminaire layout with the file's (see `relight help luminaires`); it waits for "
       "READY too.\n"
       "--up AXIS is the scene's up axis for the layout's straight-down aim; by default y for "
       "builtin:cornell_box\n"
       "and .obj files (imported as written: no axis conversion), z for .scene files.",
       {{"name", "NAME", "display name (default: the file's stem)"},
        {"max-edge", "METRES", "longest patch edge (server default 0.25 m)"},
        {"patches", "N", "aim for about N patches instead"},
        {"quality", "Q", "form-factor quality: draft, normal (default) or high"},
        {"double", "", "factor in double precision (twice the memory)"},
        {"units", "U", "OBJ length unit: m (default), cm or mm"},
        {"groups", "FILE",
         "OBJ emitter-group side file (default: FILE.groups next to the OBJ, if any)"},
        {"surfaces", "MODE", "OBJ surfaces per material (default) or per group"},
        {"wait", "", "wait for READY with a progress bar"},
        {"luminaires", "LAYOUT.csv",
         "then replace the scene's luminaire layout with this file's (implies --wait)"},
        {"up", "AXIS",
         "up axis for the layout (x, y, z, -x, -y, -z; default y for builtin:cornell_box and "
         ".obj, z for .scene)"}},
       1,
       1,
       Upload},
      {"list",
       "list the scenes",
       "",
       "Lists every scene the server knows: id, name, state, patches, factor size.",
       {},
       0,
       0,
       List},
      {"status",
       "one scene's state, groups, sizes and timings",
       "SCENE",
       "Shows one scene's state, progress, groups, sizes and timings.",
       {},
       1,
       1,
       StatusCmd},
      {"watch",
       "wait for a scene with a progress bar",
       "SCENE",
       "Shows a progress bar until the scene is READY (exit 0) or FAILED (exit 1).",
       {},
       1,
       1,
       Watch},
      {"delete",
       "delete a scene and its cached factor",
       "SCENE",
       "Cancels the scene's work and removes it and its cached factor.",
       {},
       1,
       1,
       Delete},
      {"solve", "relight: radiosity and illuminance per patch to CSV, JSON or PLY",
       "SCENE [--group NAME=SCALE|NAME=R,G,B ...] [--circuit NAME=LEVEL|NAME=R,G,B ...] "
       "[--emission FILE.csv] -o OUT",
       "Relights the scene and writes every patch's radiosity and incident illuminance to OUT: "
       ".csv (patch,\n"
       "surface, area_m2, cx cy cz, nx ny nz, b_r b_g b_b in lm/m^2, h_r h_g h_b lux lux_direct "
       "in lux), .json,\n"
       ".ply (per-vertex colours for MeshLab or Blender) or - (CSV on standard output). --group "
       "and --circuit\n"
       "set levels by name (emitter groups and luminaire circuits share one namespace; names not "
       "given are\n"
       "off); with none of --group, --circuit, --emission every emitting surface and every "
       "luminaire is on\n"
       "at its nominal output.",
       Concat({{"output", "OUT", "output file (.csv, .json, .ply, or -)", 'o'},
               {"exposure", "E", "PLY colours: radiance multiplier (default automatic)"}},
              EmissionFlags()),
       1, 1, Solve},
      {"render", "relight and render a PNG",
       "SCENE [--group ...] [--circuit ...] [--camera ... | --view NAME] [--exposure E] -o OUT.png",
       "Relights the scene and renders it to a PNG on this machine (Embree primary rays, smooth "
       "shading from\n"
       "the vertex map, tone mapping). Emission as for solve: by default every emitting surface "
       "and every\n"
       "luminaire is on. A scene named like \"Cornell box\" defaults to the box's published "
       "camera, others\n"
       "to a front view that frames the whole scene.",
       Concat(Concat({{"output", "OUT.png", "output image", 'o'},
                      {"grid", "NAME",
                       "overlay this calculation grid's illuminance (false colours, isolux lines, "
                       "legend, statistics)"}},
                     RenderFlags()),
              EmissionFlags()),
       1, 1, RenderCmd},
      {"illuminance",
       "illuminance (lux) at points or on a grid, to CSV or a false-colour PNG",
       "SCENE (--points POINTS.csv | --grid NAME) [--circuit NAME=LEVEL ...] [--group "
       "NAME=SCALE ...] -o OUT.csv|OUT.png",
       "Relights the scene and writes the illuminance at calculation points to OUT.csv: the "
       "header\n"
       "x,y,z,e_direct,e_indirect,e,e_r,e_g,e_b (metres; lux: e_direct, e_indirect and e are Y, "
       "e_r e_g e_b\n"
       "the total per channel), one line per point in order. --points POINTS.csv has the header "
       "x,y,z,nx,ny,nz\n"
       "(metres, the unit normal whose planar illuminance is measured); the set is stored on the "
       "server as\n"
       "points-HASH (16 hex digits of its exact numbers) and precomputed once: a rerun with the "
       "same file\n"
       "reuses it. --grid NAME takes a grid of `relight grid SCENE add`; with OUT.png it draws a "
       "false-colour\n"
       "plot with a legend in lux, isolux lines and the statistics. Emission as for solve, "
       "without --emission:\n"
       "with no --circuit and no --group every luminaire and emitting surface is on at nominal "
       "output. The\n"
       "last line of standard output is \"Em=E Emin=E Emax=E U0=U\" (printf %.6g, area-weighted "
       "for grids).",
       {{"points", "POINTS.csv", "points and normals, header x,y,z,nx,ny,nz"},
        {"grid", "NAME", "a stored calculation grid (relight grid SCENE list)"},
        {"output", "OUT", "output file: .csv (any object) or .png (a grid)", 'o'},
        EmissionFlags()[0],
        EmissionFlags()[1]},
       1,
       1,
       Illuminance},
      {"grid",
       "add, list or remove a scene's calculation grids",
       "SCENE add --workplane HEIGHT [--area A0,B0,A1,B1] [--spacing P] [--up x|y|z] --name NAME "
       "| SCENE list | SCENE remove --name NAME",
       "add: stores a horizontal work plane HEIGHT metres up the --up axis (default z) as the "
       "calculation\n"
       "object NAME (replacing one of that name) and prints what the server precomputed: \"grid "
       "NAME: N points,\n"
       "NU x NV cells of U x V m (spacing P m, A m^2) in T ms (server: gather G s, direct D s, K "
       "pairs, S patches\n"
       "seen)\". --area is the rectangle in the two other axes in the order x, y, z (x,y for up "
       "z; x,z for up y;\n"
       "y,z for up x; default: the scene's bounding box); --spacing the point spacing (default "
       "the EN 12464-1\n"
       "rule 0.2 x 5^log10(d) m, d the longer side). Points sit at the cell centres, half a cell "
       "in from the\n"
       "border. list: a header, then one line per object: NAME KIND POINTS SPACING_M AREA_M2 "
       "CELLS PLACE.\n"
       "remove: deletes the object NAME.",
       {{"workplane", "HEIGHT", "add: the work plane's height in metres"},
        {"area", "A0,B0,A1,B1", "add: the rectangle (default: the scene's bounding box)"},
        {"spacing", "P", "add: point spacing in metres (default: EN 12464-1)"},
        {"up", "AXIS", "add: the scene's up axis, x, y or z (default z)"},
        {"name", "NAME", "the object's name: 1-128 of A-Z a-z 0-9 . _ : -"}},
       2,
       2,
       Grid},
      {"luminaires",
       "list a scene's luminaires, or replace them from a layout CSV",
       "SCENE [LAYOUT.csv [--up AXIS]]",
       "Without LAYOUT.csv: lists the scene's luminaire layout (name, circuit, photometry, format, "
       "position,\n"
       "aim, spin, multiplier, colour, flux and direct flux in lm), then \"layout vN: K "
       "luminaires, total flux\n"
       "F lm\". With it: replaces the layout of the READY scene with the file's and prints the new "
       "version and\n"
       "the time taken on standard error. LAYOUT.csv has a header line naming its columns (any "
       "order):\n"
       "  name,photometry,x,y,z        required: unique name; FILE.ies, FILE.ldt (relative to "
       "LAYOUT.csv) or\n"
       "                               isotropic:LUMENS; the photometric centre in metres\n"
       "  circuit                      dimming circuit for --circuit (empty: the luminaire's "
       "name)\n"
       "  aim_x,aim_y,aim_z            direction of gamma 0 (empty or 0,0,0: straight down, "
       "-up)\n"
       "  spin_deg                     turn about the aim, degrees (empty: 0)\n"
       "  multiplier                   intensity scale >= 0 (empty: 1)\n"
       "  r,g,b                        linear colour scale (empty: white)\n"
       "Blank lines and lines starting with # are skipped; fields may be quoted. This command "
       "does not know\n"
       "the scene's format, so --up defaults to z: give --up y for the Cornell box and OBJ "
       "scenes.",
       {{"up", "AXIS",
         "the scene's up axis: straight down is -AXIS (x, y, z, -x, -y, -z; default z)"}},
       1,
       2,
       Luminaires},
      {"demo",
       "Cornell box: upload, wait, relight, write PNGs",
       "[--out-dir DIR]",
       "Uploads the built-in Cornell box, waits for it with a progress bar, relights it at full "
       "output,\n"
       "dimmed, warm and cool, and writes cornell_*.png to DIR (default ./relight-demo). A second "
       "run is a\n"
       "cache hit.",
       {{"out-dir", "DIR", "where the images go (relight-demo)"},
        {"patches", "N", "patches to mesh the box into (4000)"},
        {"width", "PIXELS", "image width (512)"},
        {"height", "PIXELS", "image height (the width)"},
        {"samples", "S", "S x S rays per pixel (2)"},
        {"flat", "", "flat shading"}},
       0,
       0,
       Demo},
  };
  return kCommands;
}

std::string CommandHelp(const Command& c) {
  std::string h = "usage: relight " + c.name + (c.synopsis.empty() ? "" : " " + c.synopsis) +
                  "\n\n" + c.description + "\n";
  if (!c.flags.empty()) h += "\noptions:\n" + FlagHelp(c.flags);
  h += "\nglobal options:\n" + FlagHelp(GlobalFlags());
  return h;
}

std::string MainHelp() {
  std::string h =
      "usage: relight [--server ADDR] COMMAND [ARGS...]\n\n"
      "relight talks to a relightd server: upload a scene once, then relight it in "
      "milliseconds.\n\n"
      "commands:\n";
  for (const Command& c : Commands()) {
    h += "  " + c.name + std::string(12 - c.name.size(), ' ') + c.summary + "\n";
  }
  h += "  help        relight help COMMAND shows a command's options\n";
  h += "\nglobal options (any command):\n" + FlagHelp(GlobalFlags());
  h += "\nexit codes: 0 ok, 1 refused by the server or scene FAILED, 2 usage, 3 local file, 4 not "
       "found,\n"
       "            5 server unreachable or timed out, 6 authentication\n"
       "example:\n"
       "  id=$(relight upload room.obj --patches 4000 --luminaires layout.csv)\n"
       "  relight render \"$id\" --circuit downlights=0.5 -o room.png\n";
  return h;
}

}  // namespace

int RunCli(const std::vector<std::string>& argv) {
  // Global flags may come before the command; they are parsed with it.
  std::vector<std::string> rest;
  std::string command;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    if (command.empty() && !argv[i].empty() && argv[i][0] != '-') {
      command = argv[i];
      continue;
    }
    rest.push_back(argv[i]);
    if (command.empty() && argv[i].rfind("--", 0) == 0 && argv[i].find('=') == std::string::npos &&
        i + 1 < argv.size()) {
      auto spec = std::find_if(GlobalFlags().begin(), GlobalFlags().end(),
                               [&](const FlagSpec& s) { return "--" + s.name == argv[i]; });
      if (spec != GlobalFlags().end() && !spec->value_name.empty()) rest.push_back(argv[++i]);
    }
  }
  if (command.empty() || command == "help") {
    // The topic is the first word after "help" that is neither a flag nor a
    // global flag's value: `relight --server ADDR help render` asks about
    // render, not "--server".
    std::string topic;
    for (std::size_t i = 0; command == "help" && topic.empty() && i < rest.size(); ++i) {
      if (rest[i].empty() || rest[i][0] != '-') {
        topic = rest[i];
        continue;
      }
      auto spec = std::find_if(GlobalFlags().begin(), GlobalFlags().end(),
                               [&](const FlagSpec& s) { return "--" + s.name == rest[i]; });
      if (spec != GlobalFlags().end() && !spec->value_name.empty()) ++i;
    }
    if (!topic.empty()) {
      for (const Command& c : Commands()) {
        if (c.name == topic) {
          std::printf("%s", CommandHelp(c).c_str());
          return kExitOk;
        }
      }
      std::fprintf(stderr, "relight: unknown command \"%s\"\n\n%s", topic.c_str(),
                   MainHelp().c_str());
      return kExitUsage;
    }
    const bool asked = command == "help" ||
                       std::find(rest.begin(), rest.end(), "--help") != rest.end() ||
                       std::find(rest.begin(), rest.end(), "-h") != rest.end();
    std::fprintf(asked ? stdout : stderr, "%s", MainHelp().c_str());
    return asked ? kExitOk : kExitUsage;
  }
  auto it = std::find_if(Commands().begin(), Commands().end(),
                         [&](const Command& c) { return c.name == command; });
  if (it == Commands().end()) {
    std::fprintf(stderr, "relight: unknown command \"%s\" (relight help lists them)\n",
                 command.c_str());
    return kExitUsage;
  }
  const Command& cmd = *it;
  Context ctx;
  StatusOr<Args> args = ParseArgs(rest, Concat(cmd.flags, GlobalFlags()));
  if (!args.ok()) {
    std::fprintf(stderr, "relight %s: %s\n\n%s", cmd.name.c_str(), args.status().message().c_str(),
                 CommandHelp(cmd).c_str());
    return kExitUsage;
  }
  ctx.args = std::move(*args);
  if (ctx.args.Has("help")) {
    std::printf("%s", CommandHelp(cmd).c_str());
    return kExitOk;
  }
  const int np = static_cast<int>(ctx.args.positional.size());
  if (np < cmd.min_positional || np > cmd.max_positional) {
    std::fprintf(stderr, "relight %s: expected %s\n\n%s", cmd.name.c_str(),
                 cmd.synopsis.empty() ? "no arguments" : cmd.synopsis.c_str(),
                 CommandHelp(cmd).c_str());
    return kExitUsage;
  }
  if (auto f = Connect(&ctx)) return Report(ctx, *f);
  return cmd.run(ctx);
}

}  // namespace relight::cli
