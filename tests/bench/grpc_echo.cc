#include "tests/bench/grpc_echo.h"

#include <grpcpp/generic/async_generic_service.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "client/client.h"

namespace relight::bench {
namespace {

using Clock = std::chrono::steady_clock;

grpc::ByteBuffer Payload(std::size_t bytes) {
  const std::string s(bytes, '\x5a');
  grpc::Slice slice(s);
  return grpc::ByteBuffer(&slice, 1);
}

// Answers every message with the same payload, one write at a time (the
// client keeps one request in flight, so a read never finds a write busy).
class EchoReactor : public grpc::ServerGenericBidiReactor {
 public:
  explicit EchoReactor(const grpc::ByteBuffer* answer) : answer_(answer) { StartRead(&in_); }
  void OnReadDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status::OK);
      return;
    }
    out_ = *answer_;  // shares the slices: no copy of the payload
    StartWrite(&out_);
  }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
      return;
    }
    StartRead(&in_);
  }
  void OnDone() override { delete this; }

 private:
  const grpc::ByteBuffer* answer_;
  grpc::ByteBuffer in_, out_;
};

class EchoService : public grpc::CallbackGenericService {
 public:
  explicit EchoService(std::size_t response_bytes) : answer_(Payload(response_bytes)) {}
  grpc::ServerGenericBidiReactor* CreateReactor(grpc::GenericCallbackServerContext*) override {
    return new EchoReactor(&answer_);
  }

 private:
  const grpc::ByteBuffer answer_;
};

}  // namespace

EchoResult RunGrpcEcho(std::size_t request_bytes, std::size_t response_bytes, double seconds) {
  EchoResult r;
  EchoService service(response_bytes);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterCallbackGenericService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    r.errors = 1;
    return r;
  }
  const std::shared_ptr<grpc::Channel> channel =
      grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port),
                                grpc::InsecureChannelCredentials(), client::ChannelArguments());
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  // Each step waits for its own tag, as the synchronous client does.
  auto wait = [&cq](void* want) {
    void* tag = nullptr;
    bool ok = false;
    return cq.Next(&tag, &ok) && tag == want && ok;
  };
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call =
      stub.PrepareCall(&ctx, "/relight.bench.Echo/Echo", &cq);
  int start = 0, write = 0, read = 0, done = 0;
  call->StartCall(&start);
  bool ok = wait(&start);
  const grpc::ByteBuffer request = Payload(request_bytes);
  const Clock::time_point t0 = Clock::now();
  const Clock::time_point end =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  while (ok && Clock::now() < end) {
    const Clock::time_point s = Clock::now();
    grpc::ByteBuffer in;
    call->Write(request, &write);
    ok = wait(&write);
    if (ok) {
      call->Read(&in, &read);
      ok = wait(&read) && in.Length() == response_bytes;
    }
    if (!ok) break;
    r.latency_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
    ++r.requests;
  }
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  if (!ok) ++r.errors;
  call->WritesDone(&done);
  (void)wait(&done);
  grpc::Status status;
  call->Finish(&status, &done);
  if (!wait(&done) || !status.ok()) ++r.errors;
  server->Shutdown();
  cq.Shutdown();
  void* tag = nullptr;
  bool any = false;
  while (cq.Next(&tag, &any)) {
  }
  return r;
}

}  // namespace relight::bench
