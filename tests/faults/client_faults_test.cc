// Misbehaving clients against a real relightd: a thousand clients that go
// away mid-upload or mid-stream (cancel, channel torn down, TCP connection
// cut), and a client that writes requests but never reads. The server's file
// descriptors and memory must stay flat, no work may leak, and well-behaved
// clients must keep being served with their usual latency.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <thread>

#include "server/common/mutex.h"
#include "tests/faults/fault_test_util.h"
#include "tests/faults/relightd_process.h"
#include "tests/service/service_fixture.h"

namespace relight::faults {
namespace {

using relight::testing::TempDir;
using Clock = std::chrono::steady_clock;

constexpr double kEdge = 1.0 / 14;  // 1176 patches: dense requests of 14 KB
constexpr int kPatches = 1176;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// A loopback TCP proxy in front of the server whose connections the test can
// cut at once, with an RST and no HTTP/2 goodbye: what the server sees when
// a client host dies or the network drops. One pump thread per connection.
class CuttableProxy {
 public:
  explicit CuttableProxy(int target_port) : target_port_(target_port) {
    listen_fd_ = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    socklen_t len = sizeof a;
    if (bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        listen(listen_fd_, 16) != 0 ||
        getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      ADD_FAILURE() << "proxy: cannot listen";
    }
    port_ = ntohs(a.sin_port);
    acceptor_ = std::thread([this] { AcceptLoop(); });
  }
  ~CuttableProxy() {
    stopping_ = true;
    shutdown(listen_fd_, SHUT_RDWR);
    acceptor_.join();
    close(listen_fd_);
    CutAll();
  }
  CuttableProxy(const CuttableProxy&) = delete;
  CuttableProxy& operator=(const CuttableProxy&) = delete;

  int port() const { return port_; }

  // Resets every connection through the proxy (both sides) and waits for
  // their pumps to end.
  void CutAll() EXCLUDES(mu_) {
    std::vector<Conn> conns;
    {
      MutexLock lock(&mu_);
      conns.swap(conns_);
    }
    for (Conn& c : conns) {
      for (int fd : {c.client_fd, c.server_fd}) {
        const linger hard{1, 0};  // close() sends an RST
        setsockopt(fd, SOL_SOCKET, SO_LINGER, &hard, sizeof hard);
        shutdown(fd, SHUT_RDWR);
      }
      c.pump->join();
      close(c.client_fd);
      close(c.server_fd);
    }
  }

 private:
  struct Conn {
    int client_fd, server_fd;
    std::unique_ptr<std::thread> pump;
  };

  void AcceptLoop() EXCLUDES(mu_) {
    while (!stopping_) {
      const int c = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (c < 0) return;
      const int s = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      a.sin_port = htons(static_cast<uint16_t>(target_port_));
      if (connect(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
        close(c);
        close(s);
        continue;
      }
      MutexLock lock(&mu_);
      conns_.push_back({c, s, std::make_unique<std::thread>([c, s] { Pump(c, s); })});
    }
  }

  // Copies bytes both ways until either side ends.
  static void Pump(int a, int b) {
    char buf[1 << 16];
    pollfd fds[2] = {{a, POLLIN, 0}, {b, POLLIN, 0}};
    while (poll(fds, 2, -1) > 0) {
      for (int i = 0; i < 2; ++i) {
        if (fds[i].revents == 0) continue;
        const ssize_t n = read(fds[i].fd, buf, sizeof buf);
        if (n <= 0) return;
        for (ssize_t done = 0; done < n;) {
          const ssize_t w =
              send(fds[1 - i].fd, buf + done, static_cast<std::size_t>(n - done), MSG_NOSIGNAL);
          if (w <= 0) return;
          done += w;
        }
      }
    }
  }

  const int target_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread acceptor_;
  Mutex mu_;
  std::vector<Conn> conns_ GUARDED_BY(mu_);
};

class ClientFaultsTest : public ::testing::Test {
 protected:
  ClientFaultsTest()
      : server_({dir_.File("relight.db"), dir_.File("relightd.log"), {"--threads=2"}, 0}) {}

  void SetUp() override {
    ASSERT_TRUE(server_.Start().ok());
    auto id = UploadReady(server_.client(), Box(), BoxOptions(kEdge, "target"));
    ASSERT_TRUE(id.ok()) << id.status().ToString();
    id_ = *id;
    requests_ = ProbeRequests(id_, kPatches);
  }
  void TearDown() override {
    if (HasFailure()) std::fprintf(stderr, "relightd log:\n%s\n", server_.Log().c_str());
  }

  // The server's descriptor count once it has settled: at most `limit`, or
  // unchanged for 300 ms (closing a dropped connection takes the server a
  // moment). Gives up after 20 s and returns the last count.
  int SettledFds(int limit = -1) {
    int fds = server_.OpenFds();
    Clock::time_point changed = Clock::now();
    for (const Clock::time_point end = Clock::now() + std::chrono::seconds(20);
         Clock::now() < end;) {
      if (limit >= 0 && fds <= limit) break;
      if (limit < 0 && MsSince(changed) > 300) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      const int now = server_.OpenFds();
      if (now != fds) changed = Clock::now();
      fds = now;
    }
    return fds;
  }

  // Latencies (ms) of `count` unary dense solves from a fresh client.
  std::vector<double> Latencies(int count) {
    auto c = server_.NewClient();
    std::vector<double> ms;
    for (int i = 0; i < count; ++i) {
      const Clock::time_point t0 = Clock::now();
      auto r = c->Solve(requests_[static_cast<std::size_t>(i) % requests_.size()],
                        std::chrono::milliseconds(60000));
      EXPECT_TRUE(r.ok()) << r.status().ToString();
      ms.push_back(MsSince(t0));
    }
    std::sort(ms.begin(), ms.end());
    return ms;
  }

  TempDir dir_;
  RelightdProcess server_;
  std::string id_;
  std::vector<v1::RelightRequest> requests_;
};

// One client that goes away in the middle of an upload (header and part of
// the chunks sent) or of a Relight stream (requests in flight), in one of
// three ways.
enum class Leave { kCancel, kDropChannel, kCutConnection };

void UploadAndLeave(std::shared_ptr<grpc::Channel> channel, const client::SceneData& scene,
                    const std::function<void()>& leave) {
  auto stub = v1::Relight::NewStub(channel);
  grpc::ClientContext ctx;
  v1::UploadSceneResponse response;
  auto writer = stub->UploadScene(&ctx, &response);
  v1::UploadSceneRequest msg;
  v1::SceneHeader* h = msg.mutable_header();
  h->set_name("abandoned");
  h->mutable_meshing()->set_max_edge_m(0.25f);
  for (const v1::Surface& s : scene.surfaces) *h->add_surfaces() = s;
  h->set_num_vertices(scene.vertices.size() / 3);
  h->set_num_faces(scene.faces.size() / 5);
  h->set_total_bytes(4 * (scene.vertices.size() + scene.faces.size()));
  writer->Write(msg);
  msg.Clear();
  msg.mutable_chunk()->set_sequence(0);
  msg.mutable_chunk()->mutable_vertices()->Add(scene.vertices.begin(), scene.vertices.end());
  writer->Write(msg);  // the faces never come
  leave();
  ctx.TryCancel();
  (void)writer->Finish();
}

void StreamAndLeave(std::shared_ptr<grpc::Channel> channel,
                    const std::vector<v1::RelightRequest>& requests,
                    const std::function<void()>& leave) {
  auto stub = v1::Relight::NewStub(channel);
  grpc::ClientContext ctx;
  auto stream = stub->Relight(&ctx);
  for (int k = 0; k < 8; ++k)
    stream->Write(requests[static_cast<std::size_t>(k) % requests.size()]);
  v1::RelightResponse first;
  stream->Read(&first);  // the server is working on the others now
  leave();
  ctx.TryCancel();
  (void)stream->Finish();
}

TEST_F(ClientFaultsTest, ThousandDisconnectsLeaveDescriptorsAndMemoryFlat) {
  const client::SceneData scene = Box();
  CuttableProxy proxy(server_.port());
  auto shared = grpc::CreateChannel(server_.address(), grpc::InsecureChannelCredentials());
  auto one = [&](int i) {
    const Leave how = static_cast<Leave>(i % 3);
    std::shared_ptr<grpc::Channel> channel = shared;
    if (how == Leave::kDropChannel) {
      // A channel of its own: a new TCP connection, torn down afterwards.
      grpc::ChannelArguments args;
      args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
      channel =
          grpc::CreateCustomChannel(server_.address(), grpc::InsecureChannelCredentials(), args);
    } else if (how == Leave::kCutConnection) {
      grpc::ChannelArguments args;
      args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
      channel = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(proxy.port()),
                                          grpc::InsecureChannelCredentials(), args);
    }
    auto leave = [&] {
      if (how == Leave::kCutConnection) proxy.CutAll();
    };
    if ((i / 3) % 2 == 0) {
      UploadAndLeave(channel, scene, leave);
    } else {
      StreamAndLeave(channel, requests_, leave);
    }
  };
  constexpr int kWarmUp = 100, kTotal = 1000;
  const Clock::time_point t0 = Clock::now();
  for (int i = 0; i < kWarmUp; ++i) one(i);
  const int fds0 = SettledFds();
  const int64_t rss0 = server_.RssBytes();
  for (int i = kWarmUp; i < kTotal; ++i) one(i);
  const double seconds = MsSince(t0) / 1000;
  const int fds1 = SettledFds(fds0 + 2);
  const int64_t rss1 = server_.RssBytes();
  std::printf("%d disconnects in %.1f s; server fds %d -> %d, RSS %.1f -> %.1f MiB\n", kTotal,
              seconds, fds0, fds1, double(rss0) / (1 << 20), double(rss1) / (1 << 20));
  EXPECT_LE(fds1, fds0 + 2);
  // ASan's quarantine keeps freed memory out of reuse: only a loose bound there.
  EXPECT_LT(rss1 - rss0, (kUnderSanitizer ? int64_t{512} : int64_t{20}) << 20);

  // No work left behind, and the server still answers correctly. The last
  // abandoned streams' requests can still be in the batcher for a moment after
  // their clients left (seen under ASan: 3 pending right after the loop), so
  // wait for the queues to drain, bounded: work that never drains still fails.
  auto stats = server_.client().GetServerStats();
  auto busy = [&] {
    return stats.ok() &&
           stats->pending_solves() + stats->queued_jobs() + stats->running_jobs() != 0;
  };
  for (const Clock::time_point end = Clock::now() + std::chrono::seconds(10);
       busy() && Clock::now() < end;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    stats = server_.client().GetServerStats();
  }
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->pending_solves(), 0u);
  EXPECT_EQ(stats->queued_jobs(), 0u);
  EXPECT_EQ(stats->running_jobs(), 0u);
  EXPECT_EQ(stats->uploads(), 1u);  // abandoned uploads are never submitted
  auto listed = server_.client().ListScenes();
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->size(), 1u);
  auto answers = Answers(server_.client(), requests_);
  EXPECT_TRUE(answers.ok()) << answers.status().ToString();
  EXPECT_EQ(server_.Stop(), 0);
}

TEST_F(ClientFaultsTest, ClientThatNeverReadsIsThrottledOthersAreServed) {
  const std::vector<double> before = Latencies(30);
  const int fds0 = SettledFds();
  const int64_t rss0 = server_.RssBytes();

  // Requests whose answers are large (patch and vertex radiosity, ~30 KB)
  // and cheap (the group fast path): without throttling the server would
  // queue one such answer per request written.
  v1::RelightRequest big = requests_[2];
  big.set_per_vertex(true);
  big.set_encoding(v1::PACKED_FLOATS);
  auto c = server_.NewClient();
  auto sample = c->Solve(big);
  ASSERT_TRUE(sample.ok()) << sample.status().ToString();
  const double answer_bytes = double(sample->ByteSizeLong());
  grpc::ClientContext ctx;
  auto stream = c->stub()->Relight(&ctx);
  std::atomic<int64_t> written{0};
  std::thread writer([&] {
    // Blocks once flow control pushes back; ends when the test cancels.
    for (int k = 0; k < 1000000 && stream->Write(big); ++k) written.fetch_add(1);
  });
  // Until the writes stall (no progress for 1 s).
  for (int64_t last = -1; written.load() != last;) {
    last = written.load();
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  const std::vector<double> during = Latencies(30);
  const int64_t rss1 = server_.RssBytes();
  const int64_t stalled_at = written.load();

  ctx.TryCancel();
  writer.join();
  (void)stream->Finish();
  const int fds1 = SettledFds(fds0 + 2);

  auto median = [](const std::vector<double>& v) { return v[v.size() / 2]; };
  std::printf(
      "never-reading client: stalled after %lld requests (%.0f MB of answers unread); server RSS "
      "%.1f -> %.1f MiB; other client p50 %.2f -> %.2f ms, max %.2f -> %.2f ms; fds %d -> %d\n",
      static_cast<long long>(stalled_at), double(stalled_at) * answer_bytes / 1e6,
      double(rss0) / (1 << 20), double(rss1) / (1 << 20), median(before), median(during),
      before.back(), during.back(), fds0, fds1);
  // Bounded: flow control stops the writer long before a million requests,
  // and the server holds at most kMaxInFlight (32) answers plus what the
  // HTTP/2 windows hold.
  EXPECT_LT(stalled_at, 1000000);
  EXPECT_LT(rss1 - rss0, (kUnderSanitizer ? int64_t{512} : int64_t{64}) << 20);
  // The other client: same order of latency (generous: a shared machine).
  EXPECT_LT(median(during), 10 * median(before) + 50);
  EXPECT_LT(during.back(), 5000);
  EXPECT_LE(fds1, fds0 + 2);
  auto stats = server_.client().GetServerStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->pending_solves(), 0u);
  EXPECT_EQ(server_.Stop(), 0);
}

}  // namespace
}  // namespace relight::faults
