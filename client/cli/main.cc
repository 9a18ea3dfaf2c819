// relight: the command-line client of relightd (docs/cli.md).
#include <string>
#include <vector>

#include "client/cli/commands.h"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  return relight::cli::RunCli(args);
}
