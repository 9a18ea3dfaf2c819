#include "tests/faults/relightd_process.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

extern char** environ;

namespace relight::faults {
namespace {

using Clock = std::chrono::steady_clock;

std::string ReadFrom(const std::string& path, std::size_t offset) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  in.seekg(static_cast<std::streamoff>(offset));
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The port of "... listening on 127.0.0.1:0 (port 41234, plaintext) ...", 0 if absent.
int ListeningPort(const std::string& log) {
  const std::size_t at = log.find("listening on ");
  if (at == std::string::npos) return 0;
  const std::size_t p = log.find("(port ", at);
  if (p == std::string::npos) return 0;
  return std::atoi(log.c_str() + p + 6);
}

std::string Tail(const std::string& s, std::size_t n = 4000) {
  return s.size() <= n ? s : s.substr(s.size() - n);
}

}  // namespace

int64_t FileSize(const std::string& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) return -1;
  return static_cast<int64_t>(st.st_size);
}

RelightdProcess::RelightdProcess(Options options) : options_(std::move(options)) {}

RelightdProcess::~RelightdProcess() { Kill(); }

Status RelightdProcess::Start(std::chrono::seconds timeout) {
  if (running()) return FailedPreconditionError("relightd is already running");
  std::vector<std::string> args;
  if (options_.file_size_limit_bytes > 0) {
    args = {RELIGHT_FAULT_LAUNCHER, std::to_string(options_.file_size_limit_bytes)};
  }
  args.push_back(RELIGHTD_PATH);
  args.push_back("--listen=127.0.0.1:0");
  args.push_back("--db=" + options_.db_path);
  args.insert(args.end(), options_.extra_args.begin(), options_.extra_args.end());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  const std::size_t log_offset =
      static_cast<std::size_t>(std::max<int64_t>(0, FileSize(options_.log_path)));
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, options_.log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND,
                                   0644);
  posix_spawn_file_actions_adddup2(&fa, 2, 1);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) return UnavailableError(std::string("posix_spawn relightd: ") + std::strerror(rc));
  pid_ = pid;

  const Clock::time_point deadline = Clock::now() + timeout;
  while (true) {
    const std::string log = ReadFrom(options_.log_path, log_offset);
    if (const int port = ListeningPort(log); port > 0) {
      port_ = port;
      break;
    }
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return UnavailableError("relightd exited before listening (status " + std::to_string(status) +
                              "):\n" + Tail(log));
    }
    if (Clock::now() > deadline) {
      Kill();
      return Status(StatusCode::kDeadlineExceeded,
                    "relightd did not listen within the timeout:\n" + Tail(log));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  client_ = NewClient();
  return OkStatus();
}

void RelightdProcess::Kill() {
  client_.reset();
  if (!running()) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  waitpid(pid_, &status, 0);
  pid_ = -1;
}

int RelightdProcess::Stop(std::chrono::seconds timeout) {
  client_.reset();
  if (!running()) return -1;
  ::kill(pid_, SIGTERM);
  const Clock::time_point deadline = Clock::now() + timeout;
  int status = 0;
  while (waitpid(pid_, &status, WNOHANG) != pid_) {
    if (Clock::now() > deadline) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  pid_ = -1;
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::unique_ptr<client::Client> RelightdProcess::NewClient() const {
  client::ConnectOptions o;
  o.address = address();
  return client::Client::Connect(o);
}

std::string RelightdProcess::Log() const { return ReadFrom(options_.log_path, 0); }

int RelightdProcess::OpenFds() const {
  if (!running()) return -1;
  std::error_code ec;
  int n = 0;
  for (auto it = std::filesystem::directory_iterator("/proc/" + std::to_string(pid_) + "/fd", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec)) {
    ++n;
  }
  return ec ? -1 : n;
}

int64_t RelightdProcess::RssBytes() const {
  if (!running()) return -1;
  std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atoll(line.c_str() + 6) * 1024;
  }
  return -1;
}

StatusOr<v1::SceneStatus> WatchUntil(client::Client& client, const std::string& scene_id,
                                     const std::function<bool(const v1::SceneStatus&)>& done,
                                     std::chrono::seconds timeout) {
  grpc::ClientContext ctx;
  client.Prepare(&ctx);
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  v1::WatchSceneRequest req;
  req.set_scene_id(scene_id);
  auto reader = client.stub()->WatchScene(&ctx, req);
  v1::SceneStatus st, last;
  bool seen = false;
  while (reader->Read(&st)) {
    last = st;
    seen = true;
    if (done(st)) {
      ctx.TryCancel();
      while (reader->Read(&st)) {
      }
      (void)reader->Finish();
      return last;
    }
  }
  const grpc::Status s = reader->Finish();
  if (!s.ok()) {
    return Status(static_cast<StatusCode>(s.error_code()), "WatchScene: " + s.error_message());
  }
  if (!seen) return InternalError("WatchScene ended without a status");
  return last;
}

}  // namespace relight::faults
