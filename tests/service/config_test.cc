#include "server/relightd/config.h"

#include <gtest/gtest.h>

#include <fstream>

#include "tests/service/service_fixture.h"

namespace relight::relightd {
namespace {

using testing::TempDir;

TEST(ConfigTest, DefaultsAreLoopbackAndLocalDatabase) {
  service::ServerOptions o;
  std::string help;
  ASSERT_TRUE(ParseConfig({}, &o, &help).ok());
  EXPECT_TRUE(help.empty());
  EXPECT_EQ(o.listen_address, "127.0.0.1:50051");
  EXPECT_EQ(o.db_path, "./relight.db");
  EXPECT_TRUE(o.token.empty());
  // Memory limits default to 0: the scene manager derives them from the
  // machine's memory (and the patch limit from the job's).
  EXPECT_EQ(o.scenes.memory_budget_bytes, 0u);
  EXPECT_EQ(o.scenes.job_memory_bytes, 0u);
  EXPECT_EQ(o.scenes.limits.scene.max_patches, 0);
}

TEST(ConfigTest, FlagsOverrideTheConfigFile) {
  TempDir dir;
  {
    std::ofstream f(dir.File("relightd.conf"));
    f << "# comment\nlisten = 127.0.0.1:6000\ndb = /tmp/a.db  # trailing comment\n"
         "max-batch = 8\nbatch-window-us = 250\nmemory-budget-mb = 16\njob-memory-mb = 24\n";
    std::ofstream t(dir.File("token"));
    t << "abc123\n";
  }
  service::ServerOptions o;
  std::string help;
  const Status s = ParseConfig({"--config=" + dir.File("relightd.conf"), "--db", "/tmp/b.db",
                                "--token-file=" + dir.File("token"), "--allow-insecure-remote"},
                               &o, &help);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(o.listen_address, "127.0.0.1:6000");
  EXPECT_EQ(o.db_path, "/tmp/b.db");
  EXPECT_EQ(o.batching.max_batch, 8);
  EXPECT_EQ(o.batching.window.count(), 250);
  EXPECT_EQ(o.scenes.memory_budget_bytes, uint64_t{16} << 20);
  EXPECT_EQ(o.scenes.job_memory_bytes, uint64_t{24} << 20);
  EXPECT_EQ(o.token, "abc123");  // trailing newline stripped
  EXPECT_TRUE(o.allow_insecure_remote);
}

TEST(ConfigTest, ErrorsNameTheFlagOrTheLine) {
  service::ServerOptions o;
  std::string help;
  Status s = ParseConfig({"--max-batch=zero"}, &o, &help);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("--max-batch=zero"), std::string::npos) << s.message();
  s = ParseConfig({"--no-such-flag=1"}, &o, &help);
  EXPECT_NE(s.message().find("unknown option --no-such-flag"), std::string::npos) << s.message();
  s = ParseConfig({"--token-file=/nonexistent/token"}, &o, &help);
  EXPECT_NE(s.message().find("cannot read token file"), std::string::npos) << s.message();
  TempDir dir;
  {
    std::ofstream f(dir.File("bad.conf"));
    f << "listen = 127.0.0.1:1\n\nthreads = -3\n";
  }
  s = ParseConfig({"--config=" + dir.File("bad.conf")}, &o, &help);
  EXPECT_NE(s.message().find("bad.conf:3"), std::string::npos) << s.message();
  s = ParseConfig({"--db"}, &o, &help);
  EXPECT_NE(s.message().find("--db needs a value"), std::string::npos) << s.message();
}

TEST(ConfigTest, HttpPortIsOffUnlessListenIsGiven) {
  service::ServerOptions o;
  web::HttpOptions http;
  std::string help;
  ASSERT_TRUE(ParseConfig({}, &o, &http, &help).ok());
  EXPECT_TRUE(http.listen_address.empty());
  TempDir dir;
  {
    std::ofstream f(dir.File("relightd.conf"));
    f << "http-listen = 8080\nhttp-cors-origin = http://a.example\nhttp-max-upload-mb = 3\n";
  }
  const Status s = ParseConfig({"--config=" + dir.File("relightd.conf"), "--http-root", "/srv",
                                "--http-cors-origin=http://b.example", "--max-message-mb=2"},
                               &o, &http, &help);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(http.listen_address, "127.0.0.1:8080");  // a port alone is loopback
  EXPECT_EQ(http.root, "/srv");
  EXPECT_EQ(http.cors_origins, (std::vector<std::string>{"http://a.example", "http://b.example"}));
  EXPECT_EQ(http.max_message_bytes, 2 << 20);  // the gRPC port's limit
  EXPECT_EQ(http.max_upload_bytes, std::size_t{3} << 20);
  EXPECT_EQ(web::HttpOptions().max_upload_bytes, std::size_t{256} << 20);  // the default
  const Status zero = ParseConfig({"--http-listen=0", "--http-max-upload-mb=0"}, &o, &http, &help);
  EXPECT_NE(zero.message().find("--http-max-upload-mb=0: expected an integer >= 1"),
            std::string::npos)
      << zero.message();
}

TEST(ConfigTest, HttpPortRefusesTlsAndPlaintextRemote) {
  TempDir dir;
  {
    std::ofstream c(dir.File("cert"));
    c << "pem";
  }
  service::ServerOptions o;
  web::HttpOptions http;
  std::string help;
  Status s = ParseConfig({"--http-listen=127.0.0.1:0", "--tls-cert=" + dir.File("cert"),
                          "--tls-key=" + dir.File("cert")},
                         &o, &http, &help);
  EXPECT_NE(s.message().find("--http-listen serves plaintext only"), std::string::npos)
      << s.message();
  o = {};
  http = {};
  s = ParseConfig({"--http-listen=0.0.0.0:8080"}, &o, &http, &help);
  EXPECT_NE(s.message().find("refusing plaintext HTTP"), std::string::npos) << s.message();
  o = {};
  http = {};
  EXPECT_TRUE(
      ParseConfig({"--http-listen=0.0.0.0:8080", "--allow-insecure-remote"}, &o, &http, &help)
          .ok());
  o = {};
  http = {};
  s = ParseConfig({"--http-root=/srv"}, &o, &http, &help);
  EXPECT_NE(s.message().find("need --http-listen"), std::string::npos) << s.message();
}

TEST(ConfigTest, HelpListsEveryKey) {
  service::ServerOptions o;
  std::string help;
  ASSERT_TRUE(ParseConfig({"--help"}, &o, &help).ok());
  for (const char* key :
       {"--listen", "--db", "--token-file", "--tls-cert", "--max-batch", "--memory-budget-mb",
        "--cache-budget-mb", "--allow-insecure-remote", "--http-listen", "--http-root",
        "--http-cors-origin", "--http-max-upload-mb"}) {
    EXPECT_NE(help.find(key), std::string::npos) << key;
  }
}

}  // namespace
}  // namespace relight::relightd
