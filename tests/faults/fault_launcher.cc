// relight_fault_launcher LIMIT_BYTES PROGRAM [ARGS...]: runs PROGRAM with
// RLIMIT_FSIZE = LIMIT_BYTES and SIGXFSZ ignored (an ignored disposition
// survives exec), so that a write past the limit fails with EFBIG the way a
// write to a full disk fails with ENOSPC, instead of killing the process.
// The fault tests spawn relightd through it: posix_spawn cannot set limits,
// and fork() in the multithreaded test would not be safe.
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s LIMIT_BYTES PROGRAM [ARGS...]\n", argv[0]);
    return 2;
  }
  const rlim_t limit = std::strtoull(argv[1], nullptr, 10);
  const rlimit rl{limit, limit};
  if (setrlimit(RLIMIT_FSIZE, &rl) != 0) {
    std::fprintf(stderr, "setrlimit(RLIMIT_FSIZE): %s\n", std::strerror(errno));
    return 2;
  }
  signal(SIGXFSZ, SIG_IGN);
  execv(argv[2], argv + 2);
  std::fprintf(stderr, "exec %s: %s\n", argv[2], std::strerror(errno));
  return 127;
}
