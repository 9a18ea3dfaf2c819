// relightd: flags, config, signals; everything else is relight_service.
// clang-format off
#include <utility>  // before Boost.Asio (Boost 1.74 + g++ 12, C++20)

#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
// clang-format on

#include <csignal>
#include <cstdio>
#include <thread>

#include "server/common/log.h"
#include "server/relightd/config.h"
#include "server/service/server.h"
#include "server/web/http_server.h"

int main(int argc, char** argv) {
  relight::service::ServerOptions options;
  relight::web::HttpOptions http_options;
  std::string help;
  const relight::Status parsed = relight::relightd::ParseConfig(
      std::vector<std::string>(argv + 1, argv + argc), &options, &http_options, &help);
  if (!help.empty()) {
    std::fputs(help.c_str(), stdout);
    return 0;
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "relightd: %s\n", parsed.message().c_str());
    return 2;
  }
  // Signals are handled through Boost.Asio on this thread; block them first
  // so gRPC's threads never receive them.
  boost::asio::io_context signals_io;
  boost::asio::signal_set signals(signals_io, SIGINT, SIGTERM);

  auto server = relight::service::RelightServer::Create(options);
  if (!server.ok()) {
    std::fprintf(stderr, "relightd: %s\n", server.status().ToString().c_str());
    return 1;
  }
  // The HTTP port (off unless --http-listen): forwards to the server's
  // in-process channel, so it stops first, cancelling its calls.
  std::unique_ptr<relight::web::HttpServer> http;
  if (!http_options.listen_address.empty()) {
    auto created = relight::web::HttpServer::Create(http_options, (*server)->InProcessChannel());
    if (!created.ok()) {
      std::fprintf(stderr, "relightd: %s\n", created.status().ToString().c_str());
      return 1;
    }
    http = std::move(*created);
  }
  signals.async_wait([&](const boost::system::error_code& ec, int signo) {
    if (ec) return;
    RELIGHT_LOG("received %s", signo == SIGINT ? "SIGINT" : "SIGTERM");
    if (http) http->Shutdown();
    (*server)->Shutdown();
  });
  std::thread waiter([&] {
    (*server)->Wait();
    signals_io.stop();
  });
  signals_io.run();
  if (http) http->Shutdown();
  (*server)->Shutdown();
  waiter.join();
  return 0;
}
